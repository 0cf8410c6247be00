"""Registry of third-party input files, and a verified resolver.

Each :class:`Asset` records where a file comes from (its public source and licence), its sha256
and its size. The small files the book needs (the Pinball layouts, the converted Antmaze TD3
actor) are vendored in the repository under ``data/assets/<subdir>/`` with their upstream licence
texts (``data/assets/LICENSES/``; provenance in ``data/README.md``), so a fresh clone needs nothing
beside it. :func:`resolve` looks for a file, in order, under

1. the repository's ``data/assets/`` (:data:`VENDORED`);
2. ``$ACTLIB_ASSETS`` (optional, for files kept elsewhere), as ``<root>/<subdir>/<filename>`` or
   ``<root>/<filename>``;
3. the user cache ``$ACTLIB_CACHE/assets`` (default ``~/.cache/actlib/assets``);
4. a download from the asset's ``url`` into the cache, when the asset has one and the network is
   reachable (the only code path in ``actlib`` that touches the network).

Whatever the origin, a file is used only if its size and sha256 match the registry; a mismatch
is an error that names the file, never a silent fallback. :func:`missing` (``tools/check_assets.py``)
checks that every registered asset resolves offline; the book build and ``make test`` run it first.
"""

from __future__ import annotations

import os
import urllib.error
import urllib.request
from dataclasses import dataclass
from pathlib import Path

from actlib._io import atomic_write_bytes, cache_root, sha256_bytes, sha256_file

ENV_ASSETS = "ACTLIB_ASSETS"
#: The vendored copies, committed with the repository (listed in ``data/manifest.json``).
VENDORED = Path(__file__).resolve().parents[1] / "data" / "assets"

_ABS_MDP = "https://raw.githubusercontent.com/rafarodsa/abs-mdp/959622e10369086d5086b146056bd82f64db87f7"
_RLPY = "https://raw.githubusercontent.com/rlpy/rlpy/master/rlpy/Domains/PinballConfigs"


@dataclass(frozen=True)
class Asset:
    """One external file.

    Attributes:
        name: registry key used by :func:`resolve`.
        filename: file name on disk.
        subdir: folder under an assets root (e.g. ``"antmaze"``).
        sha256: expected hex digest.
        size: expected size in bytes.
        source: human-readable provenance (repository, commit, path, licence).
        url: direct download address, or ``None`` when the file must be obtained by hand.
    """

    name: str
    filename: str
    subdir: str
    sha256: str
    size: int
    source: str
    url: str | None = None


def _pinball(name: str, filename: str, sha: str, size: int, url: str, origin: str) -> Asset:
    return Asset(name, filename, "pinball", sha, size, f"Pinball layout, {origin}", url)


REGISTRY: dict[str, Asset] = {
    asset.name: asset
    for asset in (
        Asset(
            "antmaze_td3_actor",
            "td3_actor_antmaze_medium.npz",
            "antmaze",
            "6a39158341798027f22062a23335b4ac92cadd68e80f859bee46fa0c1404926f",
            305_670,
            "TD3 low-level ant policy for antmaze-medium (rafarodsa/abs-mdp, MIT licence, commit "
            "959622e1, experiments/antmaze/antmaze-medium-play-v2/policy/td3_actor), converted to "
            "float32 numpy arrays l1..l3 weight/bias in PyTorch (out, in) layout. Vendored in "
            "data/assets/antmaze/ (conversion described in data/README.md); no public URL serves "
            "the converted file.",
            None,
        ),
        _pinball("pinball_simple_single", "pinball_simple_single.cfg",
                 "b6682c8d5581bea644acedf88fe3ec9589e5d5c0c11ac1de8729a18de2782a62", 610,
                 f"{_ABS_MDP}/envs/pinball/configs/pinball_simple_single.cfg", "rafarodsa/abs-mdp"),
        _pinball("pinball_hard_single", "pinball_hard_single.cfg",
                 "886d56cc3fbeed5cb5265b19f0f511f62ab1a79d1754eef6c1418a0092cb87d3", 1_508,
                 f"{_ABS_MDP}/envs/pinball/configs/pinball_hard_single.cfg", "rafarodsa/abs-mdp"),
        _pinball("pinball_no_obstacles", "pinball_no_obstacles.cfg",
                 "029a3c800cf7b4f2a8a298c396eb7433ff07e3bd410a3d35ef38c0f2492a7667", 212,
                 f"{_ABS_MDP}/envs/pinball/configs/pinball_no_obstacles.cfg", "rafarodsa/abs-mdp"),
        _pinball("rlpy_pinball_box", "rlpy_pinball_box.cfg",
                 "66f80a7c032700b9ba6f722e6d0627698174bc7620d0e93b1f78880fa00ae37d", 261,
                 f"{_RLPY}/pinball_box.cfg", "rlpy/rlpy"),
        _pinball("rlpy_pinball_empty", "rlpy_pinball_empty.cfg",
                 "47dad0cc4d1b4e8dbdc26275c8a890004f3dccb99ef7a01fcb72efb544e73fe1", 213,
                 f"{_RLPY}/pinball_empty.cfg", "rlpy/rlpy"),
        _pinball("rlpy_pinball_medium", "rlpy_pinball_medium.cfg",
                 "129e9b7500a5f9648da47910b715a8100eaf59b57cae6632337b1554dfdafa45", 823,
                 f"{_RLPY}/pinball_medium.cfg", "rlpy/rlpy"),
        _pinball("rlpy_pinball_simple_single", "rlpy_pinball_simple_single.cfg",
                 "a015f01b3be905f6f7497961037e41e64a886333c9fd97ba1d44e69b6e3e2f5b", 606,
                 f"{_RLPY}/pinball_simple_single.cfg", "rlpy/rlpy"),
    )
}


class AssetChecksumError(ValueError):
    """A file was found under an asset's name but its size or sha256 does not match."""


def get(name: str) -> Asset:
    """The registry entry for ``name``; ``KeyError`` listing the known names otherwise."""
    try:
        return REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown asset {name!r}; known assets: {sorted(REGISTRY)}") from None


def cache_dir() -> Path:
    """Folder for downloaded assets: ``$ACTLIB_CACHE/assets`` or ``~/.cache/actlib/assets``."""
    return cache_root() / "assets"


def _candidates(asset: Asset) -> list[Path]:
    roots = [VENDORED]
    if os.environ.get(ENV_ASSETS):
        roots.append(Path(os.environ[ENV_ASSETS]))
    roots.append(cache_dir())
    return [p for root in roots for p in (root / asset.subdir / asset.filename, root / asset.filename)]


def verify(asset: Asset, path: Path) -> Path:
    """Return ``path`` if its size and sha256 match ``asset``; raise :class:`AssetChecksumError`."""
    size = path.stat().st_size
    if size != asset.size:
        raise AssetChecksumError(
            f"asset {asset.name!r} at {path} has {size} bytes, expected {asset.size}: "
            "the file is truncated or not the registered one; delete it and fetch it again"
        )
    digest = sha256_file(path)
    if digest != asset.sha256:
        raise AssetChecksumError(
            f"asset {asset.name!r} at {path} has sha256 {digest}, expected {asset.sha256}: "
            "the file is corrupted or not the registered one; delete it and fetch it again"
        )
    return path


def _download(asset: Asset, timeout: float) -> Path:
    assert asset.url is not None
    try:
        with urllib.request.urlopen(asset.url, timeout=timeout) as response:  # noqa: S310
            payload = response.read(asset.size + 1)
    except (urllib.error.URLError, OSError) as error:
        raise FileNotFoundError(
            f"asset {asset.name!r} is not available locally and the download from {asset.url} "
            f"failed ({error}). {_how_to_get(asset)}"
        ) from error
    if len(payload) != asset.size or sha256_bytes(payload) != asset.sha256:
        raise AssetChecksumError(
            f"download of asset {asset.name!r} from {asset.url} does not match the registry "
            f"(got {len(payload)} bytes, sha256 {sha256_bytes(payload)}); nothing was saved"
        )
    return atomic_write_bytes(cache_dir() / asset.subdir / asset.filename, payload)


def _how_to_get(asset: Asset) -> str:
    return (
        f"It is vendored as {VENDORED / asset.subdir / asset.filename}: restore it with "
        f"`git checkout -- data/assets`, or place {asset.filename} (sha256 {asset.sha256}) in "
        f"${ENV_ASSETS}/{asset.subdir}/ or in {cache_dir() / asset.subdir}/. Source: {asset.source}"
    )


def resolve(name: str, *, download: bool = True, timeout: float = 30.0) -> Path:
    """Path to the verified local copy of asset ``name``.

    Args:
        name: a key of :data:`REGISTRY`.
        download: allow fetching from the asset's URL when no local copy exists.
        timeout: seconds allowed for the download.

    Raises:
        KeyError: unknown asset name.
        AssetChecksumError: a local copy exists but does not match the registry.
        FileNotFoundError: no local copy, and it could not be downloaded (message says how to get it).
    """
    asset = get(name)
    for path in _candidates(asset):
        if path.is_file():
            return verify(asset, path)
    if download and asset.url is not None:
        return _download(asset, timeout)
    raise FileNotFoundError(f"asset {name!r} not found in {[str(p) for p in _candidates(asset)]}. "
                            f"{_how_to_get(asset)}")


def available(name: str) -> bool:
    """Whether asset ``name`` resolves to a verified local file (never downloads)."""
    try:
        resolve(name, download=False)
    except (FileNotFoundError, AssetChecksumError):
        return False
    return True


def missing() -> dict[str, str]:
    """Every registered asset that does not resolve offline, mapped to the reason (empty: all good)."""
    problems = {}
    for name in REGISTRY:
        try:
            resolve(name, download=False)
        except (FileNotFoundError, AssetChecksumError) as error:
            problems[name] = str(error)
    return problems


def main() -> int:
    """Check every registered asset offline (``tools/check_assets.py``); 1 naming each missing one."""
    problems = missing()
    for name, reason in problems.items():
        print(f"asset {name!r}: {reason}")
    if problems:
        print(f"{len(problems)} of {len(REGISTRY)} assets are missing or corrupt: nothing was built")
        return 1
    print(f"all {len(REGISTRY)} assets resolve offline")
    return 0
