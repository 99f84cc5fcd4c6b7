"""fmurig orchestration: FMU build and validation, SSP loading, the multi-rate master."""
