"""Timing semantics of the master (SPEC §11) with purpose-built FMUs, checked against
the rules themselves and tick by tick against libcosim."""
import numpy as np
import pytest

from fmurig import master
from libcosim_runner import run_libcosim
from ssp_writer import ssd_text, write_archive

H = 0.001


def _system(tmp_path, test_fmu_dir, components, connections, stop=0.02, name="timing", start=0.0):
    ssd = ssd_text(name, components, connections, base_step=H, stop_time=stop, start_time=start)
    fmus = sorted({test_fmu_dir / fmu for _, fmu, _, _ in components})
    return write_archive(tmp_path / f"{name}.ssp", ssd, fmus)


CLOCK = [("t", "output", "Real")]
SAMPLER = [("u", "input", "Real"), ("seen", "output", "Real")]
GAIN = [("u", "input", "Real"), ("y", "output", "Real")]


@pytest.mark.parametrize("algorithm", ["jacobi", "feedthrough"])
def test_slow_source_fast_sink_as_libcosim_observes(tmp_path, test_fmu_dir, algorithm):
    """Source every 4 ms, sink every 1 ms: the sink's steps starting at 0–3 ms see 0,
    those at 4–7 ms see 0.004, ... (SPEC §11.2)."""
    archive = _system(tmp_path, test_fmu_dir,
                      [("source", "Clock.fmu", 0.004, CLOCK), ("sink", "Sampler.fmu", 0.001, SAMPLER)],
                      [("source", "t", "sink", "u")])
    result = master.run(archive, algorithm=algorithm, output=tmp_path / "out")
    sink = result["sink"]
    # the sink's output at t_k is what it saw at the start of its step [t_{k-1}, t_k]
    starts = sink["time"][1:] - H
    expected = np.floor(np.round(starts / 0.004, 9)) * 0.004
    assert np.allclose(sink["seen"][1:], expected, atol=1e-15)
    assert np.array_equal(result["source"]["time"], np.arange(0, 0.0201, 0.004).round(12))
    reference = run_libcosim(archive, 0.02, H, result.metadata["step_sizes"])
    assert np.allclose(reference["sink"]["seen"], sink["seen"][1:], atol=1e-15)


def test_value_produced_over_a_step_is_seen_at_its_end(tmp_path, test_fmu_dir):
    """Source stepping over [t, t+H] with H = 5 ms; a 5 ms consumer stepping at t+H sees it."""
    archive = _system(tmp_path, test_fmu_dir,
                      [("source", "Clock.fmu", 0.005, CLOCK), ("sink", "Sampler.fmu", 0.005, SAMPLER)],
                      [("source", "t", "sink", "u")])
    sink = master.run(archive, output=tmp_path / "out")["sink"]
    # at t = 10 ms the sink reports what it saw at 5 ms: the source's output of [0, 5 ms]
    assert sink["seen"][list(sink["time"]).index(0.01)] == pytest.approx(0.005)
    assert sink["seen"][list(sink["time"]).index(0.005)] == pytest.approx(0.0)


def test_feedthrough_sensor_is_seen_by_a_controller_due_at_the_same_tick(tmp_path, test_fmu_dir):
    """Clock -> Gain (feedthrough) -> Sampler, all at 4 ms. With the feedthrough pass the
    sampler's step at t sees 2·clock(t); in Jacobi mode one gain step later."""
    components = [("clock", "Clock.fmu", 0.004, CLOCK), ("sensor", "Gain.fmu", 0.004, GAIN),
                  ("controller", "Sampler.fmu", 0.004, SAMPLER)]
    connections = [("clock", "t", "sensor", "u"), ("sensor", "y", "controller", "u")]
    archive = _system(tmp_path, test_fmu_dir, components, connections)
    through = master.run(archive, output=tmp_path / "ft")["controller"]
    jacobi = master.run(archive, algorithm="jacobi", output=tmp_path / "jc")["controller"]
    starts = through["time"][1:] - 0.004
    assert np.allclose(through["seen"][1:], 2 * starts, atol=1e-15)
    assert np.allclose(jacobi["seen"][2:], 2 * (starts[1:] - 0.004), atol=1e-15)
    assert jacobi["seen"][1] == 0.0
    reference = run_libcosim(archive, 0.02, H, {"clock": 0.004, "sensor": 0.004, "controller": 0.004})
    assert np.allclose(reference["controller"]["seen"], jacobi["seen"][1:], atol=1e-15)


def test_initial_outputs_propagate_through_feedthrough(tmp_path, test_fmu_dir):
    archive = _system(tmp_path, test_fmu_dir,
                      [("clock", "Clock.fmu", None, CLOCK), ("g1", "Gain.fmu", None, GAIN),
                       ("g2", "Gain.fmu", None, GAIN)],
                      [("clock", "t", "g1", "u"), ("g1", "y", "g2", "u")], start=0.5, stop=0.503)
    result = master.run(archive, output=tmp_path / "out")
    assert result["clock"]["time"][0] == 0.5 and result["g2"]["y"][0] == 2.0  # visible at tick 0
    assert np.allclose(result["g2"]["y"], 4 * result["clock"]["t"], atol=1e-15)
