"""Studies on top of the master, through its public API (`fmurig.master`): sweeps and
their metrics, the comparison of the pan-tilt architectures and its robustness table,
gain design and tuning experiments, the quadrotor thesis's figures, the demo and plots."""
