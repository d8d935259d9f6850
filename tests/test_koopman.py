"""Koopman identification: recovery of known linear systems, LASSO, projection, files."""

import numpy as np
import pytest

import rodocp
from rodocp.collect import CollectionSettings, collect
from rodocp.dataset import DatasetError, TrajectoryDataset
from rodocp.koopman import KoopmanModel, Lifting
from rodocp.koopman.fit import (
    SOLVERS,
    GramData,
    fit_koopman,
    lasso_optimality_error,
    lasso_rows,
    lasso_rows_admm,
    least_squares_rows,
)
from rodocp.koopman.model import dataset_states


def linear_system_data(rng, n=5, m=2, trajectories=4, steps=150):
    A = rng.standard_normal((n, n))
    A = 0.95 * A / np.max(np.abs(np.linalg.eigvals(A)))
    B = rng.standard_normal((n, m))
    gram = GramData(n + m, n)
    for _ in range(trajectories):
        x = rng.standard_normal(n)
        phi, y = [], []
        for _ in range(steps):
            u = rng.standard_normal(m)
            x_next = A @ x + B @ u
            phi.append(np.r_[x, u])
            y.append(x_next)
            x = x_next
        gram.add(np.array(phi), np.array(y))
    return A, B, gram


def test_fit_recovers_known_linear_system(rng):
    A, B, gram = linear_system_data(rng)
    K = least_squares_rows(gram)
    np.testing.assert_allclose(K, np.hstack([A, B]), atol=1e-6)
    lam = np.sort_complex(np.linalg.eigvals(K[:, :5]))
    np.testing.assert_allclose(lam, np.sort_complex(np.linalg.eigvals(A)), atol=1e-6)


def test_lasso_limits_and_sparsity(rng):
    A, B, gram = linear_system_data(rng)
    K_ls = least_squares_rows(gram)
    np.testing.assert_allclose(lasso_rows(gram, 0.0, solver="osqp"), K_ls, atol=1e-6)
    np.testing.assert_allclose(lasso_rows(gram, 0.0), K_ls, atol=1e-6)  # qpOASES
    nnz = [int(np.sum(np.abs(lasso_rows(gram, a)) > 1e-6)) for a in (1e-3, 1e-1, 1.0)]
    assert nnz[0] >= nnz[1] >= nnz[2] and nnz[2] < K_ls.size
    with pytest.raises(ValueError, match="alpha must be a finite number >= 0"):
        lasso_rows(gram, -1.0)
    K, info = fit_koopman(gram, alpha=None, validation=gram, alphas=[1e-9, 1e-1])
    assert info["alpha"] == 1e-9  # the validation error picks the weak penalty here


def test_lasso_is_optimal_on_a_singular_gram_matrix(rng):
    # like delay-embedded rod states: duplicated, collinear and constant regressors make the
    # Gram matrix singular; every solver's answer must satisfy the optimality conditions, or
    # the next solver is used (HiGHS returned wrong "optimal" points on such data)
    T, alpha = 400, 1e-4
    base = rng.standard_normal((T, 4))
    phi = np.hstack([base, base[:, :1], base[:, 1:2] + 1e-9 * rng.standard_normal((T, 1)),
                     np.ones((T, 1))])
    y = phi[:, :3] @ rng.standard_normal((3, 2)) + 0.01 * rng.standard_normal((T, 2))
    gram = GramData(phi.shape[1], 2)
    gram.add(phi, y)
    Gs, Cs, D = gram.scaled()
    objective = []
    for solver in (*SOLVERS, "admm"):
        K = lasso_rows(gram, alpha, solver=solver) * D
        for i in range(2):
            assert lasso_optimality_error(Gs, Cs[i], K[i], alpha) <= 1e-5
        objective.append(sum(K[i] @ Gs @ K[i] - 2 * Cs[i] @ K[i] + alpha * np.abs(K[i]).sum()
                             for i in range(2)))
    np.testing.assert_allclose(objective, objective[0], rtol=1e-6)
    wrong = np.zeros(phi.shape[1])
    assert lasso_optimality_error(Gs, Cs[0], wrong, alpha) > 1e-2
    with pytest.raises(RuntimeError, match="failed with every solver"):  # none is that exact
        lasso_rows(gram, alpha, optimality_tol=1e-30)


def test_batched_admm_lasso_matches_the_casadi_qp(rng):
    """All rows at once by ADMM + active-set polish: the same optimum as qpOASES (objective
    and, where the solution is unique, the coefficients), with the optimality conditions met
    without any fallback to the QPs."""
    A, B, gram = linear_system_data(rng, n=6, m=3)
    Gs, Cs, D = gram.scaled()
    for alpha in (1e-4, 1e-2, 0.3):
        K_admm = lasso_rows_admm(Gs, Cs, alpha)
        K_qp = lasso_rows(gram, alpha, solver="qpoases") * D
        for i in range(Cs.shape[0]):
            assert lasso_optimality_error(Gs, Cs[i], K_admm[i], alpha) <= 1e-9
        np.testing.assert_allclose(K_admm, K_qp, atol=1e-7)  # a well-posed problem
        assert np.array_equal(K_admm == 0, np.abs(K_qp) < 1e-9)
    assert np.count_nonzero(lasso_rows_admm(Gs, Cs, 0.3)) < K_admm.size


def random_frames(rng, lead, S):
    q = rng.standard_normal((*lead, S, 3, 3))
    R, _ = np.linalg.qr(q)
    return R * np.sign(np.linalg.det(R))[..., None, None]


def test_projection_inverse_reproduces_world_shapes():
    robot = rodocp.load_robot("tendon_3seg")
    shape = rodocp.solve_statics(robot, [2, 0, 1, 0, 4, 0, 3, 0, 1])
    lifting = Lifting(num_segments=3, points_per_segment=10, projection=True)
    pts = shape.subsample(10)
    base_p, base_R = shape.segment_base_frames()
    x = lifting.state(pts, base_p, base_R)
    assert x.shape == (lifting.state_dim,) and lifting.state_dim == 90 + 18
    np.testing.assert_allclose(lifting.world_points(x), pts, atol=1e-12)
    # segment 1's projected points are its own, segment 2's start at its local origin
    local2 = x[30:60].reshape(10, 3)
    assert np.linalg.norm(local2[0]) < 0.11
    plain = Lifting(num_segments=3, projection=False)
    np.testing.assert_array_equal(plain.world_points(plain.state(pts, base_p, base_R)), pts)


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory):
    robot = rodocp.load_robot("tendon_1seg")
    path = tmp_path_factory.mktemp("koop") / "d.zarr"
    collect(robot, path, CollectionSettings(trajectories=6, steps=60, seed=1,
                                            points_per_segment=5), progress=False)
    return robot, TrajectoryDataset(path)


def test_fit_on_rod_data_predicts_and_round_trips(small_dataset, tmp_path):
    robot, data = small_dataset
    lifting = Lifting(num_segments=1, points_per_segment=5, projection=True, delays=2,
                      input="delta")
    model = KoopmanModel.fit(data, lifting, alpha=0.0, robot=robot)
    assert model.A.shape == (45, 45) and model.B.shape == (45, 3)
    np.testing.assert_array_equal(model.A[15:30, 0:15], np.eye(15))  # exact delay shift
    x, u = dataset_states(data, lifting, [0])
    k = 20
    hist = x[0, [k, k - 1, k - 2]]
    pred = model.predict(hist, u[0, k + 1:k + 11], previous_tension=u[0, k])
    truth = data.group["points"][0][k + 1:k + 11]
    assert np.mean(np.sum((pred - truth) ** 2, axis=-1)) < 1e-3
    path = model.save(tmp_path / "m.npz")
    again = KoopmanModel.load(path)
    np.testing.assert_array_equal(again.predict(hist, u[0, k + 1:k + 11], u[0, k]), pred)
    assert again.provenance["dataset_robot_hash"] == robot.spec_hash()
    sys = again.to_statespace(0.01)
    assert sys.nstates == 45 and sys.dt == 0.01
    assert again.spectral_radius() == pytest.approx(np.max(np.abs(np.linalg.eigvals(again.A))))


def test_bad_inputs_raise_clear_errors(small_dataset):
    robot, data = small_dataset
    lifting = Lifting(num_segments=1, points_per_segment=5)
    model = KoopmanModel.fit(data, lifting, alpha=0.0)
    with pytest.raises(ValueError, match=r"history must have shape \(3, 15\)"):
        model.predict(np.zeros((2, 15)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="tensions must have 3 columns"):
        model.predict(np.zeros((3, 15)), np.zeros((4, 2)))
    with pytest.raises(DatasetError, match="refusing to mix"):
        KoopmanModel.fit(data, lifting, robot=rodocp.load_robot("tendon_2seg"))
    with pytest.raises(ValueError, match="input must be one of"):
        Lifting(num_segments=1, input="du")
    with pytest.raises(ValueError, match=r"state matrix A must be 45×45"):
        KoopmanModel(lifting, np.zeros((3, 3)), np.zeros((45, 3)))


def test_fit_on_the_first_trajectories_only(small_dataset, tmp_path):
    _, data = small_dataset
    lifting = Lifting(num_segments=1, points_per_segment=5)
    part = KoopmanModel.fit(data, lifting, alpha=0.0, trajectories=4, validation_fraction=0.25)
    assert part.provenance["trajectories"] == 3 and part.provenance["validation_trajectories"] == 1
    # the same as fitting a copy of the dataset that holds just those four trajectories
    robot = rodocp.load_robot("tendon_1seg")
    path = tmp_path / "four.zarr"
    collect(robot, path, CollectionSettings(trajectories=4, steps=60, seed=1,
                                            points_per_segment=5), progress=False)
    four = KoopmanModel.fit(TrajectoryDataset(path), lifting, alpha=0.0,
                            validation_fraction=0.25)
    np.testing.assert_allclose(part.A, four.A, atol=1e-8)
    with pytest.raises(ValueError, match="holds 6 complete trajectories, 7 requested"):
        KoopmanModel.fit(data, lifting, trajectories=7)
