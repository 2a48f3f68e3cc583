"""The sections of REPORT.md, one module each; they import the shared modules of bench/report, never each other."""
