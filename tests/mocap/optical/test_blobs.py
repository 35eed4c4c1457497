"""Blob detection: accuracy against known centres, merged pairs split, odd shapes and reflections rejected."""
import numpy as np
import pytest
from scipy import ndimage
from scipy.special import erfc

from mocap.optical.blobs import BlobOptions, detect_blobs, reflection_mask


def render(shape, centres, radius_px, peak=230.0, noise_sd=2.0, dark=4.0, edge_px=0.5, rng=0, in_front=False):
    """Markers as discs with a blurred edge (the simulated rig's profile), light added (or the brighter showing
    when ``in_front``), read noise, 8-bit. Pixel centres at integer coordinates, as OpenCV's."""
    rng = np.random.default_rng(rng)
    yy, xx = np.mgrid[0:shape[0], 0:shape[1]].astype(float)
    centres = np.asarray(centres, float).reshape(-1, 2)
    radius = np.broadcast_to(np.asarray(radius_px, float), (len(centres),))
    peaks = np.broadcast_to(np.asarray(peak, float), (len(centres),))
    light = np.zeros(shape)
    for (cx, cy), r, p in zip(centres, radius, peaks, strict=True):
        spot = p * 0.5 * erfc((np.hypot(xx - cx, yy - cy) - r) / (edge_px * np.sqrt(2)))
        light = np.maximum(light, spot) if in_front else light + spot
    image = dark + light + rng.normal(0, noise_sd, shape)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def match(found, truth):
    """Distance from each true centre to the nearest found one."""
    found = np.asarray(found).reshape(-1, 2)
    return np.hypot(*(np.asarray(truth)[:, None] - found[None]).transpose(2, 0, 1)).min(axis=1)


def scattered(count, shape, rng, apart_px=20.0, margin_px=10.0):
    rng = np.random.default_rng(rng)
    points = []
    while len(points) < count:
        p = rng.uniform([margin_px, margin_px], [shape[1] - margin_px, shape[0] - margin_px])
        if all(np.hypot(*(p - q)) > apart_px for q in points):
            points.append(p)
    return np.array(points)


def pair(separation_px, rng, centre=(40.0, 40.0)):
    rng = np.random.default_rng(rng)
    angle = rng.uniform(0, np.pi)
    direction = np.array([np.cos(angle), np.sin(angle)])
    middle = np.asarray(centre) + rng.uniform(0, 1, 2)
    return np.stack([middle - separation_px / 2 * direction, middle + separation_px / 2 * direction])


# --- centroids ---------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("radius_px", [1.5, 2.5, 4.0])
def test_centroids_match_the_true_centres_to_a_few_hundredths_of_a_pixel(radius_px):
    errors = []
    for seed in range(8):
        truth = scattered(12, (240, 320), seed)
        blobs = detect_blobs(render((240, 320), truth, radius_px, rng=seed))
        assert len(blobs) == len(truth)
        errors.extend(match(blobs.centres_px, truth))
    assert np.median(errors) < 0.05 and np.percentile(errors, 95) < 0.1
    assert not blobs.split.any()


def test_saturated_markers_are_centred_too():
    truth = scattered(10, (200, 200), 3)
    blobs = detect_blobs(render((200, 200), truth, 3.0, peak=900.0))
    assert (blobs.peak == 255).all()
    assert match(blobs.centres_px, truth).max() < 0.1


def test_the_sparse_labelling_gives_the_full_image_labelling_answer():
    """Markers a few pixels apart, rows and columns of them: the compacted image's components and centroids are
    the ones a full-image labelling gives (weights: grey level above the threshold)."""
    rng = np.random.default_rng(5)
    truth = np.array([[x + rng.uniform(0, 1), y + rng.uniform(0, 1)] for x in range(12, 300, 9)
                      for y in range(12, 100, 11)])
    image = render((120, 320), truth, 1.6, rng=1)
    blobs = detect_blobs(image)
    labels, count = ndimage.label(image > 60, structure=np.ones((3, 3)))
    weight = np.where(image > 60, image.astype(float) - 60, 0.0)
    reference = np.array(ndimage.center_of_mass(weight, labels, range(1, count + 1)))[:, ::-1]
    assert len(blobs) == count == len(truth)
    assert match(blobs.centres_px, reference).max() < 1e-9
    assert blobs.stats["components"] == count and blobs.stats["split"] == 0


def test_blobs_come_top_of_the_image_first_with_their_areas_and_peaks():
    truth = np.array([[30.0, 50.0], [70.0, 10.0], [10.0, 30.0]])
    blobs = detect_blobs(render((64, 96), truth, 2.0, peak=[150.0, 200.0, 250.0], noise_sd=0.0))
    assert blobs.centres_px[:, 1].tolist() == sorted(blobs.centres_px[:, 1].tolist())
    assert np.allclose(blobs.centres_px, truth[[1, 2, 0]], atol=0.05)
    assert blobs.peak.tolist() == [204.0, 254.0, 154.0]       # the dark level 4 plus each marker's peak
    assert (blobs.areas_px >= 9).all() and (blobs.areas_px <= 25).all()


def test_a_marker_cut_by_the_image_edge_is_still_found():
    image = render((40, 40), [[0.3, 20.0], [39.6, 5.0], [20.0, 39.2]], 3.0)
    blobs = detect_blobs(image)
    assert len(blobs) == 3


def test_an_empty_image_has_no_blobs():
    blobs = detect_blobs(np.full((1024, 1280), 5, np.uint8))
    assert len(blobs) == 0 and blobs.centres_px.shape == (0, 2)


# --- merged pairs ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("radius_px", [2.0, 3.0, 5.0])
@pytest.mark.parametrize("ratio", [1.2, 1.5, 2.0, 2.5])
def test_two_overlapping_markers_split_within_half_a_pixel(radius_px, ratio):
    for seed in range(6):
        truth = pair(ratio * radius_px, seed)
        blobs = detect_blobs(render((80, 80), truth, radius_px, rng=seed))
        assert len(blobs) == 2, (seed, blobs.stats)
        assert blobs.split.all() == bool(blobs.stats["split"])     # at 2.5 radii the blobs may no longer touch
        assert blobs.split.all() or ratio > 2.0
        assert match(blobs.centres_px, truth).max() < 0.5


def test_one_marker_in_front_of_the_other_splits_too():
    for seed in range(6):
        truth = pair(1.4 * 2.5, seed)
        blobs = detect_blobs(render((80, 80), truth, 2.5, rng=seed, in_front=True))
        assert len(blobs) == 2 and match(blobs.centres_px, truth).max() < 0.5


def test_markers_of_different_depths_split():
    """The nearer marker larger (1.3x) and brighter (1.3² x), two mean radii apart."""
    for seed in range(6):
        truth = pair(2.0 * 2.3, seed)
        image = render((80, 80), truth, [2.6, 2.0], peak=[300.0, 300.0 / 1.69], rng=seed)
        blobs = detect_blobs(image)
        assert len(blobs) == 2 and match(blobs.centres_px, truth).max() < 0.5


def test_refined_splits_reach_hundredths_of_a_pixel_and_closer_pairs():
    options = BlobOptions(refine_splits=True)
    for seed in range(4):
        truth = pair(1.0 * 3.0, seed)
        blobs = detect_blobs(render((80, 80), truth, 3.0, rng=seed), options)
        assert len(blobs) == 2 and match(blobs.centres_px, truth).max() < 0.1


def test_an_oblique_marker_is_not_split_when_refining():
    """A marker seen obliquely at the image's corner is an ellipse (axes 1.35:1): the fit of one oblong marker
    explains it, so it stays one."""
    yy, xx = np.mgrid[0:60, 0:60].astype(float)
    u, v = (xx - 30.4) / 1.35, yy - 29.7
    image = np.clip(4 + 230 * 0.5 * erfc((np.hypot(u, v) - 2.5) / (0.5 * np.sqrt(2))), 0, 255).astype(np.uint8)
    blobs = detect_blobs(image, BlobOptions(refine_splits=True))
    assert len(blobs) == 1 and not blobs.split[0]
    assert match(blobs.centres_px, [[30.4, 29.7]])[0] < 0.05


def test_splitting_can_be_switched_off():
    truth = pair(2.0 * 3.0, 0)
    blobs = detect_blobs(render((80, 80), truth, 3.0), BlobOptions(split=False))
    assert len(blobs) == 1 and np.allclose(blobs.centres_px[0], truth.mean(axis=0), atol=0.1)


# --- rejection ---------------------------------------------------------------------------------------------------

def test_odd_shapes_and_sizes_are_rejected_and_counted():
    image = render((200, 300), [[40.0, 40.0]], 2.5)
    image[100:104, 20:180] = 200                    # a long bright streak (a lit edge): elongation about 40
    yy, xx = np.mgrid[0:200, 0:300]
    ring = np.abs(np.hypot(xx - 240, yy - 60) - 20) < 1.5
    image[ring] = 220                               # a ring (a lamp's reflection in a round fitting)
    image[150:195, 200:290] = 250                   # a big bright patch (a window): 4000 pixels
    image[10, 250] = 250                            # one hot pixel
    blobs = detect_blobs(image)
    assert len(blobs) == 1 and match(blobs.centres_px, [[40.0, 40.0]])[0] < 0.1
    assert blobs.stats["odd_shape"] == 2
    assert blobs.stats["too_large"] == 1
    assert blobs.stats["too_small"] == 1


def test_static_reflections_are_masked():
    spots = [[50.0, 50.0], [200.0, 120.0]]
    background = [render((160, 240), spots, 3.0, peak=200.0, rng=k) for k in range(3)]
    mask = reflection_mask(background)
    markers = [[100.0, 80.0], [52.0, 140.0]]
    frame = render((160, 240), spots + markers, 3.0, rng=9)
    assert len(detect_blobs(frame)) == 4
    blobs = detect_blobs(frame, BlobOptions(mask=mask))
    assert len(blobs) == 2 and match(blobs.centres_px, markers).max() < 0.1
    assert blobs.stats["masked_px"] > 0


# --- bad input ---------------------------------------------------------------------------------------------------

def test_bad_images_and_options_name_the_field_and_the_fix():
    with pytest.raises(ValueError, match=r"image: float64 \(10, 10\); fix: an 8-bit grey"):
        detect_blobs(np.zeros((10, 10)))
    with pytest.raises(ValueError, match="image: uint8 \\(10, 10, 3\\)"):
        detect_blobs(np.zeros((10, 10, 3), np.uint8))
    assert len(detect_blobs(np.zeros((10, 10, 1), np.uint8))) == 0
    with pytest.raises(TypeError, match="image: a list"):
        detect_blobs([[0, 1]])                                   # type: ignore[arg-type]
    with pytest.raises(ValueError, match="BlobOptions.threshold: 300 .*fix: use a grey level"):
        BlobOptions(threshold=300)
    with pytest.raises(ValueError, match="BlobOptions.round_elongation"):
        BlobOptions(round_elongation=0.5)
    with pytest.raises(ValueError, match="BlobOptions.mask: shape"):
        image = render((20, 20), [[10.0, 10.0]], 2.0)
        detect_blobs(image, BlobOptions(mask=np.zeros((10, 10), bool)))
    with pytest.raises(ValueError, match="reflection_mask: images"):
        reflection_mask([])


# --- on the simulated rig's images --------------------------------------------------------------------------------

def test_on_the_simulated_rig_centres_are_within_the_noise():
    simulate = pytest.importorskip("mocap.optical.simulate")
    camera = simulate.ring_of_cameras(1)[0]
    errors, seen, found = [], 0, 0
    for frame in range(4):
        rng = np.random.default_rng(100 + frame)
        points = rng.uniform([-1500, -1500, 0], [1500, 1500, 2000], size=(40, 3))
        view = simulate.render_view(camera, points, noise_sd=2.0, rng=frame)
        truth = view.centres_px[view.visible]
        blobs = detect_blobs(view.image)
        near = match(blobs.centres_px, truth)
        seen += len(truth)
        found += int((near < 0.5).sum())
        errors.extend(near[near < 0.5])
    assert found >= 0.97 * seen
    assert np.median(errors) < 0.05 and np.percentile(errors, 95) < 0.15


def test_a_batch_of_images_gives_each_image_its_own_blobs() -> None:
    """detect_blobs_many: what detect_blobs finds image by image (centres, areas, splits and counts), whatever the
    images' sizes and masks; blobs at the bottom of one image and the top of the next stay apart."""
    from mocap.optical.blobs import BlobOptions, detect_blobs, detect_blobs_many
    from mocap.optical.simulate import render, ring_of_cameras
    rng = np.random.default_rng(3)
    cameras = ring_of_cameras(3, 640, 512, seed=3)
    points = rng.uniform([-1400, -1400, 0], [1400, 1400, 2000], (60, 3))
    images = [render(c, points, rng=rng, reflections=np.array([[100.0, 100.0, 4.0, 250.0]])) for c in cameras]
    edge = np.zeros((40, 50), np.uint8)
    edge[-3:, 10:14] = 200                           # touching the bottom edge ...
    images.append(edge)
    images.append(edge[::-1].copy())                 # ... and the next image's top
    images.append(np.zeros((20, 20), np.uint8))      # nothing at all
    mask = np.zeros((512, 640), bool)
    mask[90:111, 90:111] = True
    options = [BlobOptions(mask=mask), BlobOptions(), BlobOptions(mask=mask), BlobOptions(), BlobOptions(),
               BlobOptions()]
    batch = detect_blobs_many(images, options)
    assert len(batch) == len(images)
    for image, option, found in zip(images, options, batch, strict=True):
        alone = detect_blobs(image, option)
        assert found.stats == alone.stats
        assert np.allclose(found.centres_px, alone.centres_px, atol=1e-9)
        assert np.array_equal(found.areas_px, alone.areas_px) and np.array_equal(found.split, alone.split)
    assert batch[0].stats["masked_px"] > 0 and batch[1].stats["masked_px"] == 0
    assert sum(b.stats["split"] for b in batch) > 0          # 60 markers: some overlap and are split
    assert [len(b) for b in batch[3:]] == [1, 1, 0]


def test_a_batch_refuses_a_wrong_number_of_options() -> None:
    from mocap.optical.blobs import BlobOptions, detect_blobs_many
    with pytest.raises(ValueError, match="2 options for 1 images; fix"):
        detect_blobs_many([np.zeros((5, 5), np.uint8)], [BlobOptions(), BlobOptions()])
