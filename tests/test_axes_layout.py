"""Layouts for d task axes (couplings.spec.layout): the d = 1 layout is the 1-DoF one, vector names take d."""
import numpy as np
import pytest

from teleop_mj.core.couplings import registered
from teleop_mj.core.couplings.spec import MEASUREMENT, Packet, Side, layout, layout_size, send_measurement


def test_layout_places_vector_names_on_d_entries():
    where = layout(("seq", "energy", "x", "v", "f"), ("x", "v", "f"), 3)
    assert where == {"seq": slice(0, 1), "energy": slice(1, 2), "x": slice(2, 5), "v": slice(5, 8),
                     "f": slice(8, 11)}
    assert layout_size(("seq", "energy", "x", "v", "f"), ("x", "v", "f"), 3) == 11


def test_bad_layouts_are_refused():
    with pytest.raises(ValueError, match="d must be >= 1"):
        layout(("x",), ("x",), 0)
    with pytest.raises(ValueError, match="vector names not in the layout"):
        Packet(("x",), vector=("y",))
    with pytest.raises(ValueError, match="vector names not in the layout"):
        Side(emit=send_measurement, act=send_measurement, signals=("a",), vector_signals=("b",))


def test_summed_mask_covers_every_entry_of_a_summed_field():
    p = Packet(("u", "x", "fresh"), summed=("fresh",), vector=("u", "x"))
    assert p.size(1) == p.width == 3
    np.testing.assert_array_equal(p.summed_mask(1), [0, 0, 1])
    np.testing.assert_array_equal(p.summed_mask(3), [0, 0, 0, 0, 0, 0, 1])


@pytest.mark.parametrize("name", sorted(registered()))
def test_every_coupling_keeps_its_1dof_layout(name):
    spec = registered()[name]
    for packet in (spec.packet_ms, spec.packet_sm):
        assert packet.size(1) == packet.width
        assert list(packet.layout(1)) == list(packet.fields)
        assert all(where.stop - where.start == 1 for where in packet.layout(1).values())
    for side in (spec.master, spec.slave):
        assert list(side.state_layout(1)) == list(side.state)
        assert list(side.signal_layout(1)) == list(side.signals)


def test_measurement_packets_are_vectors():
    spec = registered()["pp"]
    assert spec.packet_ms.layout(3) == {n: slice(3 * i, 3 * i + 3) for i, n in enumerate(MEASUREMENT)}
