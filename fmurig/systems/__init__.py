"""The shipped systems' sources — `<system>/SystemStructure.ssd` and one `<set>.ssv` per
parameter set — and the studies (`studies/*.toml`), installed with fmurig as package
data so that `fmurig build` packs the systems wherever fmurig is installed."""
