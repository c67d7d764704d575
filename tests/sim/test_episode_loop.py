"""The episode as a loop stepped from outside: `EpisodeLoop` gives `run_episode`'s episode
step by step, its hooks are called where the loop says, the typed log's views are its
columns, and the result's record round-trips."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from ballcatch.config import ScenarioConfig, replace
from ballcatch.evaluation.campaign import MACHINE_FIELDS
from ballcatch.sim.episode import LOG_COLUMNS, EpisodeLoop, episode_hooks, run_episode
from ballcatch.sim.episode_hooks import EpisodeHook
from ballcatch.sim.episode_log import EpisodeLog, log_columns
from ballcatch.sim.episode_result import EpisodeResult
from ballcatch.sim.faults import FaultInjector, draw_fault
from ballcatch.sim.judge import judge, lies_on_plate
from ballcatch.sim.link_loop import LinkFaults, LinkHook
from ballcatch.sim.throws import DEFAULT_THROWS


@pytest.fixture(scope="module")
def short() -> ScenarioConfig:
    """The default scenario cut to 0.6 s (the toss's first plan is made at 0.1 s)."""
    cfg = ScenarioConfig()
    catching = replace(cfg.catching, duration=0.6, max_duration=0.6)
    return replace(cfg, catching=catching)


def _record(episode) -> dict:
    return {k: v for k, v in episode.result.to_dict().items() if k not in MACHINE_FIELDS}


class _Counting(EpisodeHook):
    """Counts the calls of each hook, and the times the plant and controller steps saw."""

    def __init__(self) -> None:
        self.calls: dict[str, int] = {}
        self.step_times: list[float] = []
        self.control_times: list[float] = []

    def _count(self, name: str) -> None:
        self.calls[name] = self.calls.get(name, 0) + 1

    def on_reset(self, episode) -> None:
        self._count("on_reset")
        assert episode.catcher is not None and episode.world.time == 0.0

    def before_step(self, t, world) -> None:
        self._count("before_step")
        self.step_times.append(t)

    def before_control(self, t) -> None:
        self._count("before_control")
        self.control_times.append(t)

    def sense(self, sensors):
        self._count("sense")
        return sensors

    def after_control(self, t, world) -> None:
        self._count("after_control")

    def on_close(self) -> None:
        self._count("on_close")

    def record(self, result):
        before = dict(self.calls)
        self._count("record")
        return dataclasses.replace(result, fault={"counted": before})


def test_stepping_the_loop_gives_run_episodes_episode_and_calls_every_hook(short, lut_table):
    throw = DEFAULT_THROWS["toss"]
    whole = run_episode(short, throw, seed=2, perception="projected", table=lut_table)
    hook = _Counting()
    loop = EpisodeLoop(short, throw, seed=2, perception="projected", table=lut_table, hooks=[hook])
    loop.reset()
    periods = 0
    while not loop.step():
        periods += 1
        assert len(loop.log) == periods  # one row per control period run
    periods += 1
    assert loop.done and len(loop.log) == periods
    with pytest.raises(RuntimeError, match="it has ended"):
        loop.step()
    loop.close()
    stepped = loop.finish()
    np.testing.assert_array_equal(stepped.log, whole.log)
    np.testing.assert_array_equal(stepped.measurements, whole.measurements)
    counted = stepped.result.fault["counted"]
    unhooked = dataclasses.replace(stepped, result=dataclasses.replace(stepped.result, fault=None))
    assert _record(unhooked) == _record(whole)
    # every plant step, the controller's turn every decimation-th (2 kHz plant, 1 kHz control)
    n_steps = round(0.6 / loop.world.timestep) + 1
    assert counted["before_step"] == counted["after_control"] == n_steps
    assert counted["before_control"] == counted["sense"] == periods == len(whole.log)
    assert counted["on_reset"] == counted["on_close"] == 1 and "record" not in counted
    assert hook.calls["record"] == 1
    np.testing.assert_allclose(hook.control_times, whole.log.t)
    assert hook.step_times[:: loop.decimation] == hook.control_times


def test_the_hooks_of_run_episodes_options_come_in_their_order(short):
    assert episode_hooks(short) == []
    fault = draw_fault("link_loss", 0, short)
    hooks = episode_hooks(short, faults=fault, video_fps=10.0)
    assert [type(h).__name__ for h in hooks] == ["LinkHook", "FaultInjector", "VideoRecorder"]
    assert isinstance(hooks[0], LinkHook) and hooks[0].transport == "inproc"
    assert isinstance(hooks[1], FaultInjector)
    with pytest.raises(ValueError, match="acts on the link"):
        episode_hooks(short, faults=fault, link_faults=LinkFaults(cut_at=0.2))
    with pytest.raises(ValueError, match="need a link"):
        episode_hooks(short, link_faults=LinkFaults(cut_at=0.2))


def test_the_logs_views_are_its_columns():
    n = 5
    data = np.arange(n * len(LOG_COLUMNS), dtype=float).reshape(n, -1)
    log = EpisodeLog.of(data)
    assert log.n_joints == 6 and log.columns == LOG_COLUMNS == log_columns(6)
    col = {name: i for i, name in enumerate(LOG_COLUMNS)}
    np.testing.assert_array_equal(log.t, data[:, col["t"]])
    np.testing.assert_array_equal(log.ball_position, data[:, col["ball_x"] : col["ball_z"] + 1])
    np.testing.assert_array_equal(log.plate_normal, data[:, col["plate_nx"] : col["plate_nz"] + 1])
    np.testing.assert_array_equal(log.q, data[:, col["q1"] : col["q6"] + 1])
    np.testing.assert_array_equal(log.q_ref, data[:, col["q_ref1"] : col["q_ref6"] + 1])
    np.testing.assert_array_equal(log.tau, data[:, col["tau1"] : col["tau6"] + 1])
    np.testing.assert_array_equal(log.ball_on_plate_xy, data[:, [col["ball_px"], col["ball_py"]]])
    np.testing.assert_array_equal(log.column("relative_speed"), data[:, col["relative_speed"]])
    np.testing.assert_array_equal(np.asarray(log), data)
    assert len(log) == n and log.shape == data.shape and log[2, 0] == data[2, 0]
    assert len(log.head(2)) == 2
    with pytest.raises(KeyError, match="no column 'q7'"):
        log.column("q7")
    # another arm's log: the joint groups are as long as its joints
    seven = log_columns(7)
    assert len(seven) == len(LOG_COLUMNS) + 3 and "q7" in seven and "tau7" in seven
    assert EpisodeLog.of(np.zeros((2, len(seven)))).q.shape == (2, 7)
    with pytest.raises(ValueError, match="no episode log"):
        EpisodeLog.of(np.zeros((2, len(LOG_COLUMNS) + 1)))
    # one row is one period
    assert len(EpisodeLog.of(data[0])) == 1
    # the judges take the log or its rows alike
    assert (lies_on_plate(log) == lies_on_plate(data)).all()


def test_the_result_record_round_trips_and_keeps_its_order(short, lut_table, robot):
    episode = run_episode(short, DEFAULT_THROWS["lob"], seed=0, table=lut_table)
    record = episode.result.to_dict()
    names = [f.name for f in dataclasses.fields(EpisodeResult)]
    assert list(record) == names[:-2]  # no link, no fault
    back = EpisodeResult.from_dict(json.loads(json.dumps(record)))
    assert back.to_dict() == json.loads(json.dumps(record))
    assert back.outcome == episode.result.outcome and back.link is None
    with_link = dataclasses.replace(episode.result, link={"frames": 1})
    assert list(with_link.to_dict())[-1] == "link"
    with pytest.raises(ValueError, match=r"unknown field.*'colour'"):
        EpisodeResult.from_dict({**record, "colour": "red"})
    with pytest.raises(ValueError, match=r"missing field.*'outcome'"):
        EpisodeResult.from_dict({k: v for k, v in record.items() if k != "outcome"})
    # the judge reads the episode's log as it reads its rows
    typed = judge(episode.log, robot.joint_limits, declined=False)
    rows = judge(np.asarray(episode.log), robot.joint_limits, declined=False)
    assert typed == rows


def test_the_robot_says_how_many_joints_it_has(robot):
    assert robot.n_joints == 6 == len(robot.ready) == len(robot.joint_limits)
