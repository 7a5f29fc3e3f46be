"""The versions a result records are the installed ones, as importlib.metadata reads them."""

from __future__ import annotations

from importlib import metadata

from robocosim.orchestrator.common.provenance import PACKAGES, package_versions


def _metadata_version(name):
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def test_versions_are_importlib_metadatas():
    assert package_versions() == {n: _metadata_version(n) for n in PACKAGES}


def test_the_first_install_on_the_path_wins_as_for_importlib(tmp_path, monkeypatch):
    """A package installed twice (a folder early on sys.path, a user site): the version is
    the one an import would load, as importlib.metadata says; one named otherwise than
    NAME-VERSION.dist-info is read from its METADATA."""
    shadow = tmp_path / "fmpy-9.9.1.dist-info"
    shadow.mkdir()
    (shadow / "METADATA").write_text("Metadata-Version: 2.1\nName: fmpy\nVersion: 9.9.1\n")
    odd = tmp_path / "dask.dist-info"  # not NAME-VERSION: importlib.metadata reads it
    odd.mkdir()
    (odd / "METADATA").write_text("Metadata-Version: 2.1\nName: dask\nVersion: 1.2.3\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    versions = package_versions()
    assert versions["fmpy"] == "9.9.1" == _metadata_version("fmpy")
    assert versions["dask"] == _metadata_version("dask")
