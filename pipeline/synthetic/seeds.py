"""Seed ranges of synthetic subjects and trials: which belong to benchmarks, which to training."""

#: Seeds from here on belong to benchmarks; enhancer training must never use them.
BENCH_SEED = 1_000_000
#: `bench pipeline` seeds its sessions from here on, apart from the other benchmarks' trials.
PIPELINE_BENCH_SEED = 2_000_000
#: `bench uncertainty` seeds its sessions from here on (evaluation, then fitting at +1000).
UNCERTAINTY_BENCH_SEED = 3_000_000
