"""Benchmark tasks: `config` (the options of `dvi scenarios`) and `scenarios` (generation with a solvability
witness per task, and the witness checks)."""
