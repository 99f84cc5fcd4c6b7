"""The `fmurig` command line: one command per job, each a thin layer over the toolchain
(`build`, `validate`), the master (`run`) and the studies (`sweep`, `compare`, …)."""
