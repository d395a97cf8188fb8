"""One optical channel model (owc_common.optical_channel) for the link layer and the sim twin:
the same functions on both sides, and the twin's collisions and chip errors are that model's,
draw for draw."""
import numpy as np

import owc_common.optical_channel as oc
from owc_hw import link
from owc_hw.link import frame_chips, manchester
from owc_sim.twin import Light, OpticalChannel


def test_link_layer_reexports_the_one_model():
    for name in ("combine", "apply_ber", "dark", "upsample"):
        assert getattr(link, name) is getattr(oc, name)
    assert manchester.as_chips is oc.as_chips and manchester.Chips is oc.Chips


def test_twin_collision_and_errors_are_the_models():
    a, b = frame_chips(b"\x01" * 15), frame_chips(b"\x02" * 3)
    ch = OpticalChannel(3, 2, ber=0.02, seed=9)
    ch.add(Light(1, 0, a, (0, 1)))
    ch.add(Light(2, 0, b, (0, 1)))              # same slot: a collision at robot 0
    out = ch.deliver(np.ones((3, 3), bool), every_slot=True, stamp=(0, 1))
    rng = np.random.default_rng(9)               # the channel's draws, in its receiver order
    want0 = oc.combine([a, b], ber=0.02, rng=rng)
    want1 = oc.combine([b], ber=0.02, rng=rng)   # robot 1 sees robot 2 only (not itself)
    assert np.array_equal(out[0][0].chips, want0) and out[0][0].chips.size == a.size
    assert np.array_equal(out[1][0].chips, want1)
    assert out[0][1].chips.size == 0             # slot 1 dark: the round is still complete


def test_ber_zero_draws_nothing():
    rng = np.random.default_rng(0)
    state = rng.bit_generator.state
    oc.combine([[1, 0, 1]], ber=0.0, rng=rng)
    assert rng.bit_generator.state == state
