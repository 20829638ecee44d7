"""The keypoint body fit: analytic Jacobians against finite differences, recovery of synthetic poses."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fiton_usd.capture.keypoints import BODY_25
from fiton_usd.errors import InputError
from fiton_usd.fit.body import CAMERA_FROM_WORLD, FIT_JOINTS, _Problem, _project, default_focal, fit_body_keypoints


@pytest.fixture(scope="module")
def problem(open_body):
    return _Problem(open_body)


def _random_state(model, rng, pose_scale=0.2):
    beta = rng.uniform(-1, 1, 10)
    rot = np.tile(np.eye(3), (model.num_joints, 1, 1))
    for j in FIT_JOINTS[1:]:
        rot[list(model.joint_names).index(j)] = Rotation.from_rotvec(rng.normal(0, pose_scale, 3)).as_matrix()
    rot[0] = CAMERA_FROM_WORLD @ Rotation.from_euler("y", rng.uniform(-20, 20), degrees=True).as_matrix()
    return rot, beta, np.array([rng.uniform(-0.2, 0.2), 0.9, 3.2])


def _seen_keypoints(problem, rot, beta, t, w, h, rng=None, noise_px=0.0):
    """BODY_25 ``(25, 3)`` keypoints of a body seen by the default camera, with optional detector noise."""
    pts, modelled, _ = problem.keypoints(rot, beta, t, False)
    uv, _ = _project(pts, default_focal(w, h), np.array([w / 2, h / 2]), None)
    if noise_px:
        uv = uv + rng.normal(0, noise_px, uv.shape)
    return np.c_[uv, modelled.astype(float)]


def test_keypoint_jacobians_match_finite_differences(problem, open_body):
    rng = np.random.default_rng(0)
    rot, beta, t = _random_state(open_body, rng)
    pts, modelled, jac = problem.keypoints(rot, beta, t, True)
    f, c = 700.0, np.array([256.0, 256.0])
    _, juv = _project(pts, f, c, jac)
    eps = 1e-6
    na = len(problem.active)
    for col in (0, 4, 3 * (na - 1) + 2, 3 * na, 3 * na + 5, 3 * na + problem.k + 1):
        r2, b2, t2 = rot.copy(), beta.copy(), t.copy()
        if col < 3 * na:
            a, axis = divmod(col, 3)
            j = problem.active[a]
            r2[j] = rot[j] @ Rotation.from_rotvec(eps * np.eye(3)[axis]).as_matrix()
        elif col < 3 * na + problem.k:
            b2[col - 3 * na] += eps
        else:
            t2[col - 3 * na - problem.k] += eps
        moved, _, _ = problem.keypoints(r2, b2, t2, False)
        numeric = (_project(moved, f, c, None)[0] - _project(pts, f, c, None)[0]) / eps
        np.testing.assert_allclose(juv[modelled, :, col], numeric[modelled], atol=1e-3, rtol=1e-4)


def test_fit_recovers_synthetic_keypoints(problem, open_body):
    rng = np.random.default_rng(5)
    w = h = 512
    for _ in range(3):
        rot, beta, t = _random_state(open_body, rng, pose_scale=0.15)
        fit = fit_body_keypoints(open_body, _seen_keypoints(problem, rot, beta, t, w, h), w, h)
        assert np.nanmedian(fit.residual_px) < 5.0
        # the body faces the way it faced: each fitted shoulder lands on its own keypoint, not the other's
        left, right = BODY_25.index("left_shoulder"), BODY_25.index("right_shoulder")
        assert fit.residual_px[left] < 10.0 and fit.residual_px[right] < 10.0


def test_fit_refuses_without_a_torso(open_body):
    kp = np.zeros((25, 3))
    kp[BODY_25.index("nose")] = [100, 100, 0.9]
    with pytest.raises(InputError, match="torso keypoints"):
        fit_body_keypoints(open_body, kp, 512, 512)


def test_the_reported_camera_reprojects_the_avatar_posed_by_the_fit(problem, open_body):
    rng = np.random.default_rng(9)
    w = h = 512
    rot, beta, t = _random_state(open_body, rng, pose_scale=0.1)
    pts, modelled, _ = problem.keypoints(rot, beta, t, False)
    f, c = default_focal(w, h), np.array([w / 2, h / 2])
    uv, _ = _project(pts, f, c, None)
    fit = fit_body_keypoints(open_body, np.c_[uv, modelled.astype(float)], w, h)
    # the avatar in its world (pose from the fit, no translation), through K [R | t]
    world = open_body.forward(shape=fit.shape, pose=fit.pose, dtype=np.float64).joints
    names = list(open_body.joint_names)
    k, r, tt = (np.asarray(fit.camera[key]) for key in ("K", "R", "t"))
    cam = world @ r.T + tt
    px = cam @ k.T
    px = px[:, :2] / px[:, 2:3]
    knee = px[names.index("calf_l")]
    assert np.linalg.norm(knee - uv[BODY_25.index("left_knee"), :2]) < 8.0


def test_a_known_height_is_reached(problem, open_body):
    rng = np.random.default_rng(21)
    w = h = 512
    rot, beta, t = _random_state(open_body, rng, pose_scale=0.1)
    fit = fit_body_keypoints(open_body, _seen_keypoints(problem, rot, beta, t, w, h), w, h, height_m=1.66)
    tall = np.ptp(open_body.forward(shape=fit.shape, dtype=np.float64).vertices[:, 1])
    assert abs(tall - 1.66) < 0.01


def test_the_silhouette_term_brings_the_outline_onto_the_mask(problem, open_body):
    from fiton_usd.capture.masks import mask_iou
    from fiton_usd.render.camera import Camera
    from fiton_usd.render.raster import silhouette

    rng = np.random.default_rng(4)
    w, h = 256, 320
    rot, beta, t = _random_state(open_body, rng, pose_scale=0.1)
    beta[3:5] = [1.8, -1.5]  # girth the keypoints cannot see
    pts, modelled, _ = problem.keypoints(rot, beta, t, False)
    f, c = default_focal(w, h), np.array([w / 2, h / 2])
    uv, _ = _project(pts, f, c, None)
    kp = np.c_[uv, modelled.astype(float)]
    true_pose = np.stack([Rotation.from_matrix(r).as_rotvec() for r in rot])
    true_pose[0] = Rotation.from_matrix(CAMERA_FROM_WORLD.T @ rot[0]).as_rotvec()
    full_beta = np.zeros(open_body.num_shape)
    full_beta[:10] = beta
    truth_world = open_body.forward(shape=full_beta, pose=true_pose, dtype=np.float64).vertices
    root = problem.rest(beta)[0]
    cam_true = Camera.from_opencv([[f, 0, c[0]], [0, f, c[1]], [0, 0, 1]], CAMERA_FROM_WORLD,
                                  t + (np.eye(3) - CAMERA_FROM_WORLD) @ root, w, h)
    mask = silhouette(truth_world, open_body.faces, cam_true)

    def outline_iou(fit):
        cam = Camera.from_opencv(fit.camera["K"], fit.camera["R"], fit.camera["t"], w, h)
        posed = open_body.forward(shape=fit.shape, pose=fit.pose, dtype=np.float64).vertices
        return mask_iou(silhouette(posed, open_body.faces, cam), mask)

    without = outline_iou(fit_body_keypoints(open_body, kp, w, h))
    with_mask = outline_iou(fit_body_keypoints(open_body, kp, w, h, mask=mask))
    assert with_mask > without


def test_knees_never_bend_forwards_in_a_fit(problem, open_body):
    rng = np.random.default_rng(13)
    w = h = 512
    names = list(open_body.joint_names)
    for _ in range(3):
        rot, beta, t = _random_state(open_body, rng, pose_scale=0.2)
        noisy = _seen_keypoints(problem, rot, beta, t, w, h, rng, noise_px=3.0)  # detector noise
        fit = fit_body_keypoints(open_body, noisy, w, h)
        for knee in ("calf_l", "calf_r"):
            assert fit.pose[names.index(knee), 0] > -0.05, f"{knee} hyperextended: {fit.pose[names.index(knee)]}"


def test_self_intersection_proxies_are_apart_at_rest_and_meet_when_an_arm_crosses_the_chest(problem, open_body):
    from fiton_usd.fit import body as body_fit

    collisions = body_fit._Collisions(problem)
    names = list(open_body.joint_names)
    rot = np.tile(np.eye(3), (open_body.num_joints, 1, 1))
    rot[0] = CAMERA_FROM_WORLD
    t = np.array([0.0, 0.9, 3.0])
    assert collisions.overlaps(rot, np.zeros(10), t).sum() == 0
    # swing the left arm in front of the body and fold the elbow: forearm and hand go into the torso
    rot[names.index("upperarm_l")] = Rotation.from_euler("y", -150, degrees=True).as_matrix()
    rot[names.index("lowerarm_l")] = Rotation.from_euler("z", -60, degrees=True).as_matrix()
    crossed = collisions.overlaps(rot, np.zeros(10), t)
    assert crossed.sum() > 0.05
    assert collisions.cost(rot, np.zeros(10), t) > 0
    # the residual's Jacobian is the derivative of the overlap (finite differences, pose columns)
    na = len(problem.active)
    ncols = 3 * na + problem.k + 3
    r, jac = collisions.residuals(rot, np.zeros(10), t, ncols)
    assert np.abs(jac).max() > 0
    eps = 1e-6
    for joint in ("upperarm_l", "lowerarm_l", "spine_02"):
        a = problem.active.index(names.index(joint))
        for axis in range(3):
            moved = rot.copy()
            j = names.index(joint)
            moved[j] = rot[j] @ Rotation.from_rotvec(eps * np.eye(3)[axis]).as_matrix()
            r2, _ = collisions.residuals(moved, np.zeros(10), t, ncols)
            np.testing.assert_allclose((r2 - r) / eps, jac[:, 3 * a + axis], atol=1e-3 * body_fit.COLLISION_PX_PER_M)


def test_elbows_are_hinges_that_bend_the_forearm_forwards_and_twist_freely(problem, open_body):
    from fiton_usd.fit.body import JOINT_LIMIT_PX, _hinge_residual

    names = list(open_body.joint_names)
    rest = open_body.forward(dtype=np.float64).joints
    for shoulder, elbow, wrist in (("upperarm_l", "lowerarm_l", "hand_l"), ("upperarm_r", "lowerarm_r", "hand_r")):
        frame, twist_free = problem.hinges[names.index(elbow)]
        assert twist_free
        np.testing.assert_allclose(frame @ frame.T, np.eye(3), atol=1e-9)
        pose = np.zeros((open_body.num_joints, 3))
        pose[names.index(elbow)] = 0.8 * frame[0]
        bent = open_body.forward(pose=pose, dtype=np.float64).joints
        # bending about the hinge axis folds the arm: the hand comes towards the shoulder
        reach = [np.linalg.norm(j[names.index(wrist)] - j[names.index(shoulder)]) for j in (rest, bent)]
        assert reach[0] - reach[1] > 0.05
        assert bent[names.index(wrist), 2] - rest[names.index(wrist), 2] > 0.03  # forwards, not backwards
        # flexion and forearm twist are free, in any order; hyperextension and a sideways bend are not
        exp = lambda v: Rotation.from_rotvec(v).as_matrix()  # noqa: E731
        hinge, bone, bend_dir = frame
        for free in (exp(0.8 * hinge), exp(0.8 * bone), exp(1.5 * hinge) @ exp(0.5 * bone)):
            assert np.abs(_hinge_residual(free, (frame, twist_free))[0]).max() < 1e-9
        for limited in (exp(-0.3 * hinge), exp(0.3 * hinge) @ exp(0.5 * bend_dir), exp(1.5 * hinge + 1.5 * bone)):
            r, jac = _hinge_residual(limited, (frame, twist_free))
            assert np.abs(r).max() > 0
            eps = 1e-7
            numeric = np.stack([(_hinge_residual(limited @ exp(eps * e), (frame, twist_free))[0] - r) / eps
                                for e in np.eye(3)], -1)
            np.testing.assert_allclose(jac, numeric, atol=1e-3 * JOINT_LIMIT_PX)


def test_a_huge_mask_is_downsampled_and_the_silhouette_keeps_the_photos_pixels(problem, open_body):
    from scipy import ndimage

    from fiton_usd.fit.body import SILHOUETTE_MAX_SIDE, _Silhouette

    rot = np.tile(np.eye(3), (open_body.num_joints, 1, 1))
    rot[0] = CAMERA_FROM_WORLD
    beta, t = np.zeros(problem.k), np.array([0.0, 0.9, 3.0])
    yy, xx = np.mgrid[:512, :512]
    small = ((xx - 256) / 60.0) ** 2 + ((yy - 256) / 200.0) ** 2 < 1  # a person-sized ellipse
    large = ndimage.zoom(small.astype(np.uint8), 4, order=0) > 0  # the same at 2048 px
    assert max(large.shape) > SILHOUETTE_MAX_SIDE
    f, c = default_focal(512, 512), np.array([256.0, 256.0])
    r_small, _ = _Silhouette(problem, small).residuals(rot, beta, t, f, c)
    r_large, _ = _Silhouette(problem, large).residuals(rot, beta, t, 4 * f, 4 * c)
    assert _Silhouette(problem, large).shape[0] <= SILHOUETTE_MAX_SIDE
    # the same picture four times larger: every residual (in pixels) four times larger
    np.testing.assert_allclose(np.abs(r_large).sum() / np.abs(r_small).sum(), 4.0, rtol=0.05)


def test_a_known_camera_distance_fixes_the_scale_one_photo_leaves_open(problem, open_body):
    rng = np.random.default_rng(21)
    w = h = 512
    pelvis = np.array([list(open_body.joint_names).index("pelvis")])

    def tall(beta):
        return np.ptp((problem.template + problem.vdirs @ beta[: problem.k])[:, 1])

    free, known = [], []
    for _ in range(4):
        rot, beta, t = _random_state(open_body, rng, pose_scale=0.1)
        kp = _seen_keypoints(problem, rot, beta, t, w, h, rng, noise_px=2.0)
        depth = problem.carried_points(rot, beta, t, pelvis, np.zeros((1, 3)), False)[0][0, 2]
        free.append(abs(tall(fit_body_keypoints(open_body, kp, w, h).shape) - tall(beta)))
        known.append(abs(tall(fit_body_keypoints(open_body, kp, w, h, distance_m=depth).shape) - tall(beta)))
    assert np.median(known) < 0.025
    assert np.median(known) < 0.5 * np.median(free)
    with pytest.raises(InputError, match="distance"):
        fit_body_keypoints(open_body, kp, w, h, distance_m=0.01)
    with pytest.raises(InputError, match="empty"):
        fit_body_keypoints(open_body, kp, w, h, mask=np.zeros((h, w), bool))
    with pytest.raises(InputError, match="shape"):
        fit_body_keypoints(open_body, kp, w, h, mask=np.ones((h, w, 1), bool))


def test_smpl_skeletons_get_the_self_intersection_term_too(smpl_layout_body, problem):
    from fiton_usd import models
    from fiton_usd.fit import body as body_fit

    smpl = models.load(smpl_layout_body)
    collisions = body_fit._Collisions(_Problem(smpl))
    # forearms and hands against the four torso proxies, calves and feet against each other: as open-body
    assert len(collisions.pairs) == len(body_fit._Collisions(problem).pairs) == 2 * 2 * 4 + 2 * 2
    rot = np.tile(np.eye(3), (smpl.num_joints, 1, 1))
    rot[0] = CAMERA_FROM_WORLD
    assert collisions.overlaps(rot, np.zeros(10), np.array([0.0, 0.9, 3.0])).sum() == 0
