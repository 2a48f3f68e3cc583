# `make bench` and `make test` set everything up on a fresh machine (Python >= 3.10 and pip only).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-$(shell cksum pyproject.toml | cut -d' ' -f1)
BUDGET ?= quick
SEEDS  ?= 0,1,2
PROTOCOL ?= fixed
export BENCH_THREADS ?= 1

.PHONY: setup bench test test-slow test-fast mutants keep-mutants ablations smoke report lint clean

setup: $(STAMP)

# Idempotent: reinstalls only when pyproject.toml changed (the stamp carries its checksum).
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check -e ".[dev]"
	# imitation 1.0.1 pins gymnasium~=0.29 (no Hopper-v5/Walker2d-v5): install it without its pins; its runtime
	# needs are listed in pyproject.toml. See docs/setup.md, "Why imitation is installed with --no-deps".
	$(BIN)/python -m pip install -q --disable-pip-version-check --no-deps imitation==1.0.1
	rm -f $(VENV)/.installed-*
	touch $@

bench: setup
	$(BIN)/bench run --methods all --envs all --budget $(BUDGET) --seeds $(SEEDS) --protocol $(PROTOCOL)
	$(BIN)/bench report

# Two sets that together are the whole suite: `make test` everything not marked slow (minutes), `make test-slow` the
# end-to-end and kill-and-resume tests. Both on 2 workers (pytest-xdist); a hung test fails with its stack after
# --timeout seconds (pytest-timeout). PYTEST_ARGS adds options (CI: --durations=15).
PYTEST := $(BIN)/python -m pytest -q -n 2 --timeout 900 $(PYTEST_ARGS)
test: setup
	$(PYTEST) -m "not slow"

# Ray (~240 MB installed) only for the slow set's Ray-executor test: `make test` does without it.
RAY_STAMP := $(VENV)/.installed-ray
$(RAY_STAMP): $(STAMP)
	$(BIN)/python -m pip install -q --disable-pip-version-check -e ".[dev,ray]"
	touch $@

test-slow: setup $(RAY_STAMP)
	$(PYTEST) -m slow

# The maths, the reward wrapper, the statistics and the validators: a couple of minutes here.
FAST_TESTS := tests/test_maths.py tests/test_wrapper.py tests/test_stats.py tests/test_irl.py tests/test_config.py \
              tests/test_demos.py tests/test_envs.py tests/test_epic.py tests/test_report_measures.py
test-fast: setup
	$(BIN)/python -m pytest -q $(FAST_TESTS)

# Mutation testing ([tool.mutmut] in pyproject.toml names the files and the tests); prints the killed share and
# the surviving mutants. Long: hours on 2 cores for the whole set; `make mutants MUTANTS='bench.report.stats*'` for one
# module.
# mutmut's per-mutant results (mutants/**/*.meta) are committed under results/mutants/ so that a run on a fresh
# machine continues where the last one stopped: mutmut keeps a mutant's result while its function and the tests
# that cover it are unchanged (edit a selected test and its functions' mutants start over). Its tests run in order
# of their call time, setup not counted: a slow shared fixture would run first for every mutant, so the selected
# tests fit in their own bodies.
MUTANTS ?=
MUTANT_RESULTS := results/mutants
mutants: setup
	@test ! -d $(MUTANT_RESULTS) || (cd $(MUTANT_RESULTS) && for f in $$(find . -name '*.meta'); do \
	  test -f ../../mutants/$$f || install -D -m 644 $$f ../../mutants/$$f; done)
	BENCH_THREADS=1 $(BIN)/mutmut run --max-children 2 $(MUTANTS) || true
	$(MAKE) --no-print-directory keep-mutants
	$(BIN)/mutmut results --all true | awk -F': ' '/: /{n[$$NF]++} END{for (s in n) print s, n[s]; \
	  t = 0; for (s in n) if (s != "not checked") t += n[s]; \
	  if (t) printf "killed %d of %d checked (%.1f%%; no tests and timeouts count as survivors)\n", n["killed"], t, 100 * n["killed"] / t}'
	$(BIN)/mutmut results

keep-mutants:
	cd mutants && for f in $$(find . -name '*.meta'); do install -D -m 644 $$f ../$(MUTANT_RESULTS)/$$f; done

# The reward-only ablations of the reproduction (REPORT.md, "Does SOLO-IRL reproduce?"): one variant per line,
# a method and the options it sets away from the faithful config. Each `bench run --stages reward` skips what is
# finished, so a rerun continues. `make ablations ABLATION_SEEDS=1,2 ABLATIONS='"solo-irl"'` adds seeds. The noise
# levels ask only how f ranks states, so they stop after stage 1 (epochs_stage2=0; the report shows no r̃ for them), as
# does fakes = s + ν at σ 0.3 on every env (no generator, noise broader than Hopper's own σ of 0.00316). Hopper's
# row of s + ν at σ 0.3 through both stages: `make ablations ABLATION_ENVS=Hopper-v5 ABLATIONS='"solo-irl --set
# $(SOLO).fakes=noisy_input --set $(SOLO).noise_std=0.3"'`.
ABLATION_ENVS  ?= all
ABLATION_SEEDS ?= 0
SOLO := methods.solo-irl
ABLATIONS ?= \
  "solo-irl --set $(SOLO).fakes=noisy_input" \
  "solo-irl --set $(SOLO).leaky_slope=0.2 --set $(SOLO).init=lecun_normal --set $(SOLO).f_dropout_in_stage2=true" \
  "solo-irl --set $(SOLO).adv_weight=0" \
  "solo-irl --set $(SOLO).reward_rule=refined" \
  "solo-irl --set $(SOLO).noise_std=0.001 --set $(SOLO).epochs_stage2=0" \
  "solo-irl --set $(SOLO).noise_std=0.0316 --set $(SOLO).epochs_stage2=0" \
  "solo-irl --set $(SOLO).noise_std=0.1 --set $(SOLO).epochs_stage2=0" \
  "solo-irl --set $(SOLO).noise_std=0.3 --set $(SOLO).epochs_stage2=0" \
  "solo-irl --set $(SOLO).fakes=noisy_input --set $(SOLO).noise_std=0.3 --set $(SOLO).epochs_stage2=0" \
  "logreg-irl --set methods.logreg-irl.weight_decay=0" \
  "logreg-irl --set methods.logreg-irl.optimizer=adamw" \
  "solo-irl" \
  "logreg-irl"
ablations: setup
	@for variant in $(ABLATIONS); do \
	  $(BIN)/bench run --stages reward --budget quick --envs $(ABLATION_ENVS) --seeds $(ABLATION_SEEDS) \
	    --methods $$variant || exit $$?; \
	done

smoke: setup
	$(BIN)/bench run --methods all --envs all --budget smoke --results results/smoke --protocol $(PROTOCOL)

report: setup
	$(BIN)/bench report

lint: setup
	$(BIN)/ruff check .
	$(BIN)/lint-imports

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
