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
                samples[name][v.name.decode()].append(last_value(observer, index, v))
    return samples


def last_value(observer, index, variable):
    """The observed value of one variable of a slave, as a float."""
    if variable.type == CosimVariableType.REAL.value:
        return observer.last_real_values(index, [variable.reference])[0]
    if variable.type == CosimVariableType.BOOLEAN.value:
        return float(observer.last_boolean_values(index, [variable.reference])[0])
    return float(observer.last_integer_values(index, [variable.reference])[0])


def run_libcosim_fmu(fmu, stop_time, step):
    """{"time": [...], output: [...]} of one FMU in libcosim at t_k = k·step, k >= 1."""
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_step_size(step_size=int(round(step * 1e9)))
    index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(fmu), instance_name="system"))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    outputs = [v for v in execution.slave_variables(index) if v.causality == CosimVariableCausality.OUTPUT.value]
    columns = {"time": [], **{v.name.decode(): [] for v in outputs}}
    for k in range(1, round(stop_time / step) + 1):
        assert execution.step(1)
        columns["time"].append(k * step)
        for v in outputs:
            columns[v.name.decode()].append(last_value(observer, index, v))
    return columns
