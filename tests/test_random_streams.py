"""Random streams never share a key (issue #35): a target is never a training point, a
run's noise never repeats a trajectory's."""

import itertools

import numpy as np
import pytest

import rodocp
from rodocp.collect import CollectionSettings
from rodocp.control.scenario import scenario
from rodocp.data import RampHoldSchedule
from rodocp.random_streams import OVERLAPPING, Stream, generator, key


def _state(seq: np.random.SeedSequence) -> tuple:
    return tuple(seq.generate_state(4))


def test_no_two_streams_share_a_key():
    # a few seeds and draw keys of every stream: every (stream, seed, keys) has its own state
    states = {}
    for stream in Stream:
        for seed, k in itertools.product(range(4), range(4)):
            keys = () if stream in (Stream.TARGETS, Stream.TUNING_TARGETS,
                                    Stream.TRUE_ROBOTS) else (k,)
            if not keys and k:
                continue
            states.setdefault(_state(key(stream, seed, *keys)), set()).add((stream, seed, keys))
    shared = {s: owners for s, owners in states.items() if len(owners) > 1}
    assert not shared
    # the layout before the fix shared keys: target k was trajectory 7's schedule of seed k
    assert _state(key(Stream.TARGETS, 3, layout=OVERLAPPING)) == \
        _state(key(Stream.SCHEDULES, 3, 7, layout=OVERLAPPING))
    assert _state(key(Stream.RUN_NOISE, 2, 29, layout=OVERLAPPING)) == \
        _state(key(Stream.TRAINING_NOISE, 2, 29, layout=OVERLAPPING))


def test_a_target_is_not_a_training_point():
    robot = rodocp.load_robot("tendon_1seg")
    for k in range(3):
        target = generator(Stream.TARGETS, k).uniform(0.0, 8.0, robot.num_tendons)
        first_ramp = RampHoldSchedule(robot.num_tendons, seed=k, index=7).targets[0]
        assert not np.allclose(target, first_ramp)
        # as it was before the fix
        old = generator(Stream.TARGETS, k, layout=OVERLAPPING).uniform(0.0, 8.0, 3)
        np.testing.assert_array_equal(old, first_ramp)


def test_the_schedules_keep_the_key_of_every_collected_data_set():
    # the training data (and every model fitted on it) stay valid: the schedule's key is the
    # entropy [seed, index] of the first data sets
    s = CollectionSettings(seed=2).schedule(3, 5)
    np.testing.assert_array_equal(
        s.targets, np.random.default_rng([2, 5]).uniform(0.0, 8.0, (5, 3)))


def test_a_runs_noise_is_not_a_training_trajectorys_noise():
    w = scenario("realistic", 2)
    run = w.sensor(10, run=29).rng.normal(size=4)
    training = generator(Stream.TRAINING_NOISE, 2, 29).normal(size=4)
    assert not np.allclose(run, training)
    old = scenario("realistic", 2, OVERLAPPING)
    np.testing.assert_array_equal(
        old.sensor(10, run=29).rng.normal(size=4),
        generator(Stream.TRAINING_NOISE, 2, 29, layout=OVERLAPPING).normal(size=4))


def test_bad_seeds_and_layouts_are_refused():
    with pytest.raises(ValueError, match="seeds are integers >= 0"):
        generator(Stream.TARGETS, -1)
    with pytest.raises(ValueError, match="unknown random-stream layout 'mixed'; allowed"):
        generator(Stream.TARGETS, 0, layout="mixed")
    with pytest.raises(ValueError, match="unknown random-stream layout"):
        scenario("ideal", 0, "mixed")
    with pytest.raises(ValueError, match="predates the recollection_noise stream"):
        generator(Stream.RECOLLECTION_NOISE, 0, 1, layout=OVERLAPPING)
