"""Benchmark harness for imitation and inverse reinforcement learning (SOLO-IRL, Table 1 and beyond).

Layers, each importing only those below it (`make lint` checks it with import-linter):

    bench.cli, bench.perf        the command line
    bench.report                 REPORT.md: tables, statistics (rliable), figures (seaborn)
    bench.run                    a job as a sequence of stages, the grid and its executors, `bench status`
    bench.stages                 experts, RL on a learned reward, evaluation, reward diagnostics, resumable training
    methods                      the plugins (methods.base is their interface)
    bench.core                   envs and protocols, budgets and configs, the results store, seeding, errors,
                                 policies, SB3 agents, rollouts, the Demonstrations type
"""

__version__ = "0.1.0"
