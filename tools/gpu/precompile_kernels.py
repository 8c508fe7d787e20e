"""Build the CUDA binaries of every Warp kernel that training loads, ahead of time, on a machine
without a GPU, so that a fresh GPU machine starts from a warm kernel cache.

A fresh GPU machine spends minutes compiling Warp kernels (Newton, MuJoCo-Warp, perception, fusion)
before the first training step: 360 s for three runs at once on an H100 (docs/BENCHMARKS.md). NVRTC
ships inside Warp and needs no GPU, so this tool
1. trains one tiny iteration on the CPU (``reward=o2g``, fusion on), which loads every module that a
   training step launches and fixes the overloads of the generic kernels, then
2. compiles each of those modules for the GPU, in Warp's kernel-cache layout, into ``out``:
   CUBIN for ``arch`` (90 = H100 and H200) and PTX for ``ptx_arch`` (75, what Warp picks by default
   when the driver is newer than its CUDA toolkit).

On the GPU machine, point ``WARP_CACHE_PATH`` at the unpacked folder; Warp then loads these binaries
where the module hashes match and compiles the rest as usual (its log says "(cached)" or
"(compiled)" per module). A module whose code takes another path on CUDA than on the CPU is simply
compiled there.

    python tools/gpu/precompile_kernels.py out=.gpu/warpcache          # about 10 min on 2 cores
    tar -C .gpu -czf .gpu/warpcache.tgz warpcache
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))


def _options(argv: list[str]) -> dict[str, str]:
    known = {"out": ".gpu/warpcache", "arch": "90", "ptx_arch": "75"}
    for arg in argv:
        key, sep, value = arg.partition("=")
        if not sep or key not in known:
            raise SystemExit(f"precompile_kernels: unknown argument {arg!r}; known: "
                             + ", ".join(f"{k}=<{v}>" for k, v in known.items()))
        known[key] = value
    return known


def main(argv: list[str]) -> None:
    opts = _options(argv)
    import warp as wp
    from hydra import compose, initialize_config_dir

    from gamma_newton.config import register_configs
    from gamma_newton.rl.train import train

    register_configs()
    with initialize_config_dir(version_base=None, config_dir=str(REPO / "conf")):
        cfg = compose(config_name="train", overrides=["device=cpu", "env.num_envs=2", "train.max_iterations=1",
                                                      "train.runner.num_steps_per_env=12", "reward=o2g"])
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as run_dir:
        train(cfg, run_dir)
    print(f"CPU iteration done in {time.perf_counter() - t0:.0f} s", flush=True)

    from warp._src import context as wpc

    loaded = [m for m in list(wpc.user_modules.values()) if m.execs]
    out = Path(opts["out"]).resolve()
    out.mkdir(parents=True, exist_ok=True)
    # Warp writes "<cache>/<version>/<module id>/<module id>.<arch>.{cubin,ptx}", the layout its JIT reads.
    wp.config.kernel_cache_dir = str(out / wp.config.version)
    targets = [(int(opts["arch"]), False), (int(opts["ptx_arch"]), True)]
    t0 = time.perf_counter()
    failed = []
    for i, module in enumerate(loaded):
        block_dims = sorted({block_dim for (_, block_dim) in module.execs})
        for block_dim in block_dims:
            options = module.resolve_options(wp.config, block_dim=block_dim)
            for arch, use_ptx in targets:
                try:
                    module._compile(None, None, output_arch=arch, use_ptx=use_ptx, options=options)
                except Exception as error:  # one failed module must not cost the others
                    failed.append(f"{module.name} (block_dim {block_dim}, arch {arch}): {error}")
        print(f"[{i + 1}/{len(loaded)}] {module.name} ({time.perf_counter() - t0:.0f} s)", flush=True)
    files = [p for p in out.rglob("*") if p.suffix in (".cubin", ".ptx")]
    size = sum(p.stat().st_size for p in files) / 2**20
    print(f"{len(loaded)} modules, {len(files)} binaries, {size:.1f} MiB in {out} "
          f"({time.perf_counter() - t0:.0f} s)")
    for line in failed:
        print("failed:", line)


if __name__ == "__main__":
    main(sys.argv[1:])
