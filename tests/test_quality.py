"""Quality presets: valid settings, ordered from cheap to accurate, clear errors for bad names."""

import pytest

from vrr.errors import VrrInputError
from vrr.methods import quality

# How much work a setting asks for, relative: slices per diopter × wavelengths per channel.
WAVELENGTHS = {1: 1, 3: 3, "spectral": 31}


def work(p):
    return (1 / p.step_d) * WAVELENGTHS[p.wavelengths_per_channel]


def test_the_three_presets_exist_and_have_valid_settings():
    assert quality.names() == ("draft", "standard", "high")
    for name in quality.names():
        p = quality.preset(name)
        quality._check(p)  # raises on an invalid setting
        assert p.name == name
        s = p.settings()
        assert set(s) == {"step_d", "crop_energy", "wavelengths_per_channel", "precision"}
        assert s["step_d"] == p.step_d and s["precision"] in ("single", "double")
        assert 20 < p.worst_psnr_db <= p.psnr_db < 80
        assert 0 < p.edge_rmse < 0.1 and 0 < p.delta_e2000 < 5 and p.relative_time > 0


def test_an_invalid_setting_is_caught():
    good = quality.preset("standard")
    for field, bad in (("step_d", 0.0), ("crop_energy", 1.5), ("wavelengths_per_channel", 2),
                       ("wavelengths_per_channel", True), ("precision", "half")):
        broken = quality.Preset(**{**good.__dict__, field: bad})
        with pytest.raises(VrrInputError, match=field):
            quality._check(broken)


def test_draft_is_cheaper_and_less_accurate_than_standard_than_high():
    d, s, h = (quality.preset(n) for n in ("draft", "standard", "high"))
    # cheaper: less work by construction, and less time as measured
    assert work(d) < work(s) < work(h)
    assert d.relative_time < s.relative_time < h.relative_time
    # less accurate, on every measure the study reports
    assert d.psnr_db < s.psnr_db < h.psnr_db
    assert d.worst_psnr_db < s.worst_psnr_db < h.worst_psnr_db
    assert d.edge_rmse > s.edge_rmse > h.edge_rmse
    assert d.delta_e2000 > s.delta_e2000 > h.delta_e2000


@pytest.mark.parametrize("bad", ["best", "", "Draft", None, 1])
def test_an_unknown_name_is_refused_with_the_valid_ones(bad):
    with pytest.raises(VrrInputError, match="draft, standard, high") as info:
        quality.preset(bad)
    assert repr(bad) in str(info.value)
    with pytest.raises(VrrInputError, match="draft, standard, high"):
        quality.describe(bad)


def test_describe_states_the_settings_and_the_expected_error():
    for name in quality.names():
        p = quality.preset(name)
        text = quality.describe(name)
        assert text.startswith(f"quality {name}:")
        assert f"{p.psnr_db:.1f} dB" in text and f"{p.delta_e2000:.2f}" in text
        assert f"{p.edge_rmse:.3f}" in text and "docs/accuracy.md" in text
        assert f"{p.crop_energy:g}" in text and p.precision in text
    assert "1/4 D" in quality.describe("draft")
    assert "31 wavelengths" in quality.describe("high")
