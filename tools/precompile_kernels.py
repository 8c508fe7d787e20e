"""Build the CUDA binaries of every Warp kernel that training loads, ahead of time and without a
GPU, so that compute nodes start from a warm kernel cache instead of compiling for minutes.

    python tools/precompile_kernels.py out=/shared/warpcache              # on a login node (no GPU)
    python tools/precompile_kernels.py out=/shared/warpcache archive=warpcache.tgz   # also a tarball to copy
    python tools/precompile_kernels.py out=/shared/warpcache robot=spot grasp=oracle # the kernels of that config too
    WARP_CACHE_PATH=/shared/warpcache python train.py sim.cuda_output=cubin           # on the GPU node

A fresh GPU node spends minutes compiling Warp kernels (Newton, MuJoCo-Warp, perception, fusion)
before the first training step: 238.9 s for a 1024-world env on one H100 (docs/BENCHMARKS.md).
NVRTC ships inside Warp and needs no GPU, so this tool
1. trains one tiny iteration on the CPU (``reward=o2g``, a superset of the paper's terms;
   fusion on; any other ``key=value`` argument overrides that config, so that a run with another
   robot, predictor or render order finds its kernels too; runs into one ``out`` add up), which
   launches every kernel of a training step and fixes the overloads of the generic
   kernels, recording the ``block_dim`` that each launch asks for, then
2. compiles each launched module as CUDA CUBIN for ``arch`` (90 = H100 and H200), in Warp's
   kernel-cache layout, into ``out/<warp version>``: the folder Warp reads when
   ``WARP_CACHE_PATH=out``.

A module's hash covers its ``block_dim``. The CPU runs every launch with block_dim 1, CUDA with the
requested one (256 when none is given), so the modules are compiled for the requested block_dim,
not for the one the CPU used. ``sim.cuda_output=cubin`` makes Warp load these binaries (by default
it would look for PTX, when the driver is newer than its CUDA toolkit); it loads them where the
module hashes match and compiles the rest as usual, and its log says "(cached)" or "(compiled)"
per module. Modules that take another code path on CUDA (tile kernels that need libmathdx) are
compiled there. With the cache the 1024-world env built in 53.4 s instead of 238.9 s on one H100
(60 of 70 modules loaded).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def kernel_cache_dir(out: Path, warp_version: str) -> Path:
    """The folder that ``WARP_CACHE_PATH=out`` makes Warp read: ``out/<warp version>``.

    Warp (since 1.13) keeps each version's binaries in a subfolder of the path it is given, so
    binaries written straight into ``out`` would never be found, and every module would compile.
    """
    return Path(out) / warp_version


def write_archive(out: Path, cache: Path, archive: Path) -> int:
    """Tar the binaries under ``cache`` with paths relative to ``out``; returns the file count.

    The binaries and their .meta are all Warp needs to skip a compile; sources and the per-process
    build folders (``<module>_p<pid>_t<thread>``) stay behind. The paths keep the version folder,
    so ``tar -xzf ARCHIVE -C DIR`` and ``WARP_CACHE_PATH=DIR`` put them where Warp reads.
    """
    import re
    import tarfile

    count = 0
    with tarfile.open(archive, "w:gz") as tar:
        for path in sorted(cache.rglob("*")):
            if path.suffix in (".cubin", ".meta") and not re.search(r"_p\d+_t\d+", path.parent.name):
                tar.add(path, arcname=str(path.relative_to(out)))
                count += 1
    return count


def _options(argv: list[str]) -> tuple[dict[str, str], list[str]]:
    """``(options, overrides)``: this tool's own ``out``, ``arch`` and ``archive``, and every other
    ``key=value`` as a Hydra override of the training config whose kernels are compiled (e.g.
    ``robot=spot``, ``grasp=oracle``, ``sim.render.order=pixel_priority``)."""
    known = {"out": "warpcache", "arch": "90", "archive": ""}
    overrides = []
    for arg in argv:
        key, sep, value = arg.partition("=")
        if not sep:
            raise SystemExit(f"precompile_kernels: {arg!r} is not key=value; give "
                             + ", ".join(f"{k}=<{v}>" for k, v in known.items())
                             + " and any training override (robot=spot, grasp=oracle, ...)")
        if key in known:
            known[key] = value
        else:
            overrides.append(arg)
    return known, overrides


def main(argv: list[str]) -> None:
    opts, overrides = _options(argv)
    import warp as wp
    from hydra import compose, initialize_config_dir

    from gamma_newton.config import register_configs
    from gamma_newton.rl.train import train

    from warp._src import context as wpc

    requested: dict[object, set] = {}
    launch = wpc.launch

    def recording_launch(kernel, *args, block_dim=None, **kwargs):
        module = kernel.module
        requested.setdefault(module, set()).add(block_dim if block_dim and block_dim > 0 else None)
        return launch(kernel, *args, block_dim=block_dim, **kwargs)

    # wp.launch for callers, context.launch for Warp's own helpers (launch_tiled, capture_while).
    wp.launch = wpc.launch = recording_launch
    register_configs()
    with initialize_config_dir(version_base=None, config_dir=str(REPO / "conf")):
        # The user's overrides may change the config, not the tiny CPU run that launches its kernels.
        cfg = compose(config_name="train", overrides=["reward=o2g", *overrides, "device=cpu", "env.num_envs=2",
                                                      "train.max_iterations=1", "train.runner.num_steps_per_env=12"])
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as run_dir:
        train(cfg, run_dir)
    print(f"CPU iteration done in {time.perf_counter() - t0:.0f} s", flush=True)

    wp.launch = wpc.launch = launch
    loaded = [m for m in requested if m.execs]
    out = Path(opts["out"]).resolve()
    cache = kernel_cache_dir(out, wp.config.version)
    cache.mkdir(parents=True, exist_ok=True)
    # Warp writes "<cache>/<module id>/<module id>.<arch>.{cubin,ptx}", the layout its JIT reads.
    wp.config.kernel_cache_dir = str(cache)
    arch = int(opts["arch"])
    t0 = time.perf_counter()
    failed = []
    for i, module in enumerate(loaded):
        # None = CUDA's default for the module (its "block_dim" option, 256 unless set)
        for block_dim in sorted(requested[module], key=lambda b: -1 if b is None else b):
            options = module.resolve_options(wp.config, block_dim=block_dim)
            try:
                module._compile(None, None, output_arch=arch, use_ptx=False, options=options)
            except Exception as error:  # one failed module must not cost the others
                first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
                failed.append(f"{module.name} (block_dim {options['block_dim']}): {first}")
        print(f"[{i + 1}/{len(loaded)}] {module.name} ({time.perf_counter() - t0:.0f} s)", flush=True)
    files = list(cache.rglob("*.cubin"))
    size = sum(p.stat().st_size for p in files) / 2**20
    print(f"{len(loaded)} modules, {len(files)} binaries, {size:.1f} MiB in {cache} "
          f"({time.perf_counter() - t0:.0f} s)")
    for line in failed:
        print("failed:", line)
    if opts["archive"]:
        count = write_archive(out, cache, Path(opts["archive"]))
        print(f"wrote {opts['archive']} ({count} files): unpack it with `tar -xzf {Path(opts['archive']).name} -C DIR` "
              f"and set WARP_CACHE_PATH=DIR and sim.cuda_output=cubin")

if __name__ == "__main__":
    main(sys.argv[1:])
