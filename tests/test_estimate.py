"""State estimation (rodocp.control.estimate): for the rod NMPC the output offset, the slow
modes of a linearized step and the Kalman filter on them; for the Koopman MPC the input
observer and the integral action."""

import numpy as np
import pytest

from rodocp.control.estimate import ModalKalman, OutputOffset, make_estimator
from rodocp.control.estimate.modal_kalman import slow_modes
from rodocp.control.terminal import LinearizedStep


def test_the_output_offset_starts_at_the_first_difference_and_filters_the_rest():
    est = OutputOffset(gain=0.25)
    est.start(None)
    est.correct(np.array([1.0, 2.0]), np.zeros(2))
    np.testing.assert_array_equal(est.disturbance, [1.0, 2.0])
    est.correct(np.array([3.0, 2.0]), np.zeros(2))
    np.testing.assert_allclose(est.disturbance, [1.5, 2.0])
    with pytest.raises(ValueError, match="disturbance_gain"):
        OutputOffset(gain=0.0)
    with pytest.raises(ValueError, match="estimator must be one of"):
        make_estimator("ekf")


def test_slow_modes_span_the_invariant_subspace_of_the_largest_eigenvalues():
    rng = np.random.default_rng(0)
    n = 40
    # a real matrix with known eigenvalues: 3 complex pairs and the rest real, |λ| < 1
    blocks = [np.array([[r * np.cos(t), -r * np.sin(t)], [r * np.sin(t), r * np.cos(t)]])
              for r, t in ((0.99, 0.1), (0.95, 0.4), (0.9, 1.0))]
    D = np.zeros((n, n))
    for i, b in enumerate(blocks):
        D[2 * i:2 * i + 2, 2 * i:2 * i + 2] = b
    D[6:, 6:] = np.diag(rng.uniform(0.0, 0.5, n - 6))
    T = rng.normal(size=(n, n))
    A = T @ D @ np.linalg.inv(T)
    V, A_r, values, group = slow_modes(A, 4)
    np.testing.assert_array_equal(group, [0, 0, 1, 1])
    assert V.shape == (n, 4)
    np.testing.assert_allclose(A @ V, V @ A_r, atol=1e-8 * np.abs(A).max())
    np.testing.assert_allclose(np.sort(np.abs(np.linalg.eigvals(A_r))), [0.95, 0.95, 0.99, 0.99],
                               rtol=1e-8)
    np.testing.assert_allclose(np.sort(np.abs(values)), [0.95, 0.95, 0.99, 0.99], rtol=1e-8)


class LinearPrediction:
    """A linear model z⁺ = A z + B u, y⁺ = C z + D u standing in for the rod model."""

    def __init__(self, lin: LinearizedStep, z0: np.ndarray):
        self.lin, self.z = lin, z0.copy()
        self.y = lin.C @ z0

    def step(self, u):
        self.y = self.lin.C @ self.z + self.lin.D @ u
        self.z = self.lin.A @ self.z + self.lin.B @ u

    def add_to_state(self, dz):
        self.z = self.z + dz


def test_the_modal_kalman_filter_brings_a_model_out_of_phase_back_to_the_plant():
    # plant and model: the same lightly damped oscillators, both at rest, until an unmodelled
    # kick sets the plant swinging; the output offset alone never corrects the model's state
    # (the swing is left to d, which chases it), the filter does
    rng = np.random.default_rng(1)
    n, m, ny = 6, 1, 8
    blocks = [np.array([[r * np.cos(t), -r * np.sin(t)], [r * np.sin(t), r * np.cos(t)]])
              for r, t in ((0.995, 0.15), (0.98, 0.5), (0.5, 1.0))]
    A = np.zeros((n, n))
    for i, b in enumerate(blocks):
        A[2 * i:2 * i + 2, 2 * i:2 * i + 2] = b
    C = rng.normal(size=(ny, n)) * 1e-2
    lin = LinearizedStep(A, rng.normal(size=(n, m)), C, np.zeros((ny, m)), np.zeros(n),
                         np.zeros(m), np.zeros(ny))
    kick = np.r_[1.0, 0.0, 0.5, 0.0, 0.0, 0.0]

    def run(estimator):
        plant, model = LinearPrediction(lin, np.zeros(n)), LinearPrediction(lin, np.zeros(n))
        estimator.start(model, lin)
        errors = []  # the innovation: the measured points the estimate did not predict
        for k in range(300):
            estimator.apply(model)
            if k == 20:
                plant.z = plant.z + kick
            plant.step(np.zeros(m))
            model.step(np.zeros(m))
            if estimator.disturbance is not None:
                errors.append(np.abs(plant.y - model.y - estimator.disturbance).max())
            estimator.correct(plant.y, model.y)
        return np.array(errors), np.abs(plant.z - model.z)[:4].max()

    errors, phase = run(ModalKalman(modes=4, mode_noise=1e-3, disturbance_noise=1e-6,
                                    measurement_noise=1e-4))
    offset_errors, offset_phase = run(OutputOffset())
    assert phase < 0.05 * offset_phase  # the slow modes' state: corrected / never
    assert errors[-50:].max() < 0.05 * offset_errors[-50:].max()


def test_the_modal_kalman_filter_needs_the_rod_model_s_linearization():
    with pytest.raises(ValueError, match="linearized at the target"):
        ModalKalman().start(None, None)
    with pytest.raises(ValueError, match="modes"):
        ModalKalman(modes=0)


def test_the_koopman_mpcs_input_observer_recovers_a_constant_input_offset():
    """``InputDisturbanceObserver`` (LinearMPC's ``offset_free``): on a plant that is the model
    with a constant input offset, gain 1 finds the offset from one prediction error, and a
    smaller gain converges to it geometrically."""
    from types import SimpleNamespace

    from rodocp.control.estimate import InputDisturbanceObserver

    rng = np.random.default_rng(3)
    n, m = 6, 2
    A, B = 0.9 * np.eye(n) + 0.01 * rng.normal(size=(n, n)), rng.normal(size=(n, m))
    model = SimpleNamespace(A=A, B=B, lifting=SimpleNamespace(state_dim=n))
    offset = np.array([0.3, -0.2])
    for gain, steps, tol in ((1.0, 1, 1e-12), (0.5, 40, 1e-9)):
        observer = InputDisturbanceObserver(gain)
        observer.start(model, m)
        x = rng.normal(size=n)
        for _ in range(steps + 1):
            observer.correct(x)
            v = rng.normal(size=m)
            observer.predict(x, v)
            x = A @ x + B @ (v + offset)  # the plant
        observer.correct(x)
        np.testing.assert_allclose(observer.disturbance, offset, atol=tol)
    with pytest.raises(ValueError, match="offset_free must be a gain"):
        InputDisturbanceObserver(0.0)


def test_the_koopman_mpcs_integral_action_moves_the_reference_against_the_error():
    from rodocp.control.estimate import IntegralAction

    action = IntegralAction(0.25)
    action.start(np.array([1.0, 2.0]))
    action.correct(np.array([0.6, 2.0, 9.0]))  # the points first, then the rest of the state
    np.testing.assert_allclose(action.reference, [1.1, 2.0])
    np.testing.assert_allclose(action.target, [1.0, 2.0])
