"""libcosim (libcosimpy) as the independent reference master: run an SSP archive and
sample every component's outputs at its own communication points."""
from libcosimpy.CosimEnums import CosimVariableCausality, CosimVariableType
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver


def run_libcosim(archive, stop_time, base_step, step_sizes):
    """{component: {"time": [...], output: [...]}} from libcosim, at t_k for k >= 1
    (its observer holds no values before the first step)."""
    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(ssp_path=str(archive))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    slaves = {info.name.decode(): info.index for info in execution.slave_infos()}
    readers = {}
    for name, index in slaves.items():
        outputs = [v for v in execution.slave_variables(index)
                   if v.causality == CosimVariableCausality.OUTPUT.value]
        readers[name] = outputs
    multiples = {name: round(step_sizes[name] / base_step) for name in slaves}
    samples = {name: {"time": [], **{v.name.decode(): [] for v in readers[name]}} for name in slaves}
    for k in range(1, round(stop_time / base_step) + 1):
        assert execution.step(1)
        for name, index in slaves.items():
            if k % multiples[name]:
                continue
            samples[name]["time"].append(k * base_step)
            for v in readers[name]:
                if v.type == CosimVariableType.REAL.value:
                    value = observer.last_real_values(index, [v.reference])[0]
                elif v.type == CosimVariableType.BOOLEAN.value:
                    value = float(observer.last_boolean_values(index, [v.reference])[0])
                else:
                    value = float(observer.last_integer_values(index, [v.reference])[0])
                samples[name][v.name.decode()].append(value)
    return samples
