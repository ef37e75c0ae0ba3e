from __future__ import annotations

import numpy as np
import pytest

from torchrl_warmstart.problems.path_tracking.tracks import (TRACKS_ENV_VAR, TrackDownloadError,
                                                             TrackNotFoundError, download_tracks,
                                                             generate_track, get_track,
                                                             list_tracks, save_track)
from torchrl_warmstart.problems.path_tracking.tracks.__main__ import main as tracks_cli


def test_unknown_track_error_names_track_places_and_fix(tmp_path, monkeypatch):
    for d in ("envdir", "configured"):  # existing places that lack the track
        (tmp_path / d).mkdir()
    monkeypatch.setenv(TRACKS_ENV_VAR, str(tmp_path / "envdir"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    with pytest.raises(TrackNotFoundError) as ei:
        get_track("Monza", tmp_path / "configured")
    msg = str(ei.value)
    assert "'Monza'" in msg
    assert str(tmp_path / "configured") in msg
    assert str(tmp_path / "envdir") in msg
    assert str(tmp_path / "cache") in msg
    assert "python -m torchrl_warmstart.tracks download" in msg
    assert TRACKS_ENV_VAR in msg


def test_resolution_order_configured_then_env_then_cache(tmp_path, monkeypatch):
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "cache"
    save_track(generate_track(1, name="mytrack"), a / "mytrack_centerline.csv")
    save_track(generate_track(2, name="mytrack"), b / "mytrack_centerline.csv")
    save_track(generate_track(3, name="mytrack"), c / "torchrl_warmstart" / "tracks" / "mytrack.csv")
    monkeypatch.setenv(TRACKS_ENV_VAR, str(b))
    monkeypatch.setenv("XDG_CACHE_HOME", str(c))
    assert get_track("mytrack", a).source.startswith(str(a))
    assert get_track("mytrack").source.startswith(str(b))
    monkeypatch.delenv(TRACKS_ENV_VAR)
    assert get_track("mytrack").source.startswith(str(c))


def test_catalogue_names_are_case_insensitive(f1tenth_dir):
    assert get_track("zandvoort", f1tenth_dir).name == "Zandvoort"


def test_download_from_mirror_verifies_checksums(tmp_path, f1tenth_dir):
    url = f"file://{f1tenth_dir}/{{track}}_centerline.csv"
    paths = download_tracks(["IMS", "Sochi"], dest=tmp_path, url_template=url)
    assert [p.name for p in paths] == ["IMS_centerline.csv", "Sochi_centerline.csv"]
    assert get_track("IMS", tmp_path).num_points == 805


def test_download_rejects_corrupted_file_and_writes_nothing(tmp_path, f1tenth_dir):
    mirror = tmp_path / "mirror"
    mirror.mkdir()
    data = (f1tenth_dir / "IMS_centerline.csv").read_bytes()
    (mirror / "IMS_centerline.csv").write_bytes(data.replace(b"1.1", b"1.2", 1))
    dest = tmp_path / "dest"
    with pytest.raises(TrackDownloadError, match="checksum mismatch"):
        download_tracks(["IMS"], dest=dest, url_template=f"file://{mirror}/{{track}}_centerline.csv")
    assert not (dest / "IMS_centerline.csv").exists()
    assert not list(dest.glob("*")) if dest.exists() else True


def test_download_offline_error_says_what_to_do(tmp_path):
    with pytest.raises(TrackDownloadError, match=TRACKS_ENV_VAR):
        download_tracks(["IMS"], dest=tmp_path, url_template=str(tmp_path / "none" / "{track}.csv"))


def test_download_unknown_track(tmp_path):
    with pytest.raises(TrackDownloadError, match="unknown track 'Monza'"):
        download_tracks(["Monza"], dest=tmp_path)


def test_cli_list_and_download(tmp_path, f1tenth_dir, capsys, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.delenv(TRACKS_ENV_VAR, raising=False)
    assert tracks_cli(["list"]) == 0
    out = capsys.readouterr().out
    assert "Zandvoort" in out and "MISSING" in out and "generated_0" in out
    rc = tracks_cli(["download", "BrandsHatch", "--url",
                     f"file://{f1tenth_dir}/{{track}}_centerline.csv"])
    assert rc == 0
    assert tracks_cli(["list"]) == 0
    out = capsys.readouterr().out
    line = [ln for ln in out.splitlines() if ln.startswith("BrandsHatch")][0]
    assert "user cache" in line
    names = {loc.name for loc in list_tracks()}
    assert {"Zandvoort", "generated_0"} <= names


def test_generated_tracks_ship_in_assets():
    t = get_track("generated_0")
    g = generate_track(0)
    assert np.allclose(t.xy, g.xy)


def test_hairpin_names_are_generated():
    from torchrl_warmstart.problems.path_tracking.tracks import generate_hairpin_track, get_track

    t = get_track("hairpin_4")
    assert t.name == "hairpin_4" and np.array_equal(t.xy, generate_hairpin_track(4).xy)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_tight_hairpin_tracks_ship_in_assets_and_match_the_generator(seed):
    from torchrl_warmstart.problems.path_tracking.tracks import generate_hairpin_track
    from torchrl_warmstart.problems.path_tracking.tracks.registry import assets_track_dir

    name = f"hairpin_{seed}_r0.8-1.0"
    assert (assets_track_dir() / f"{name}_centerline.csv").is_file()
    t = get_track(name)
    g = generate_hairpin_track(seed, hairpin_radius=0.8, max_radius=1.0)
    assert t.name == name and np.allclose(t.xy, g.xy, atol=1e-9)
    assert abs(float(t.curvature_radius(1).min()) - 0.8) < 0.04


def test_tight_hairpin_names_regenerate_without_a_file():
    from torchrl_warmstart.problems.path_tracking.tracks import generate_hairpin_track

    t = get_track("hairpin_7_r0.9-1.0")
    g = generate_hairpin_track(7, hairpin_radius=0.9, max_radius=1.0)
    assert t.name == "hairpin_7_r0.9-1.0" and np.array_equal(t.xy, g.xy)
