"""Seed ranges of synthetic subjects and trials: which belong to benchmarks, which to training."""

#: Seeds from here on belong to benchmarks; enhancer training must never use them.
BENCH_SEED = 1_000_000
