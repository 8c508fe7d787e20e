"""What the CUDA compiler made of a Warp kernel: registers, local memory, shared memory and how many
blocks one multiprocessor holds at once (the occupancy that bounds a latency-bound kernel).

A bench reports this beside its timings, so that a kernel that got slower or faster can be told
apart by its resources (registers per thread cap the blocks per multiprocessor) before a profiler
is needed. Nothing here runs on a step path.
"""

from __future__ import annotations

import ctypes

import warp as wp

# H100 / H200 (compute capability 9.0) per multiprocessor, for the estimate when the driver's
# occupancy query is not reachable: 64 Ki registers, allocated per warp in units of 256, 2048
# threads, 32 blocks, 228 KiB of shared memory of which each block also reserves 1 KiB.
_REGISTERS_PER_SM = 65536
_REGISTER_UNIT_PER_WARP = 256
_THREADS_PER_SM = 2048
_BLOCKS_PER_SM = 32
_SHARED_PER_SM = 228 * 1024
_SHARED_RESERVED_PER_BLOCK = 1024


def estimated_blocks_per_sm(registers: int, block_dim: int, shared_bytes: int) -> int:
    """Blocks of ``block_dim`` threads that one compute-capability-9.0 multiprocessor holds at once,
    given ``registers`` per thread and ``shared_bytes`` of static shared memory per block: the least
    of the register, thread, block and shared-memory limits."""
    warps = -(-block_dim // 32)
    per_warp = -(-max(registers, 1) * 32 // _REGISTER_UNIT_PER_WARP) * _REGISTER_UNIT_PER_WARP
    by_registers = (_REGISTERS_PER_SM // per_warp) // warps
    by_threads = _THREADS_PER_SM // (warps * 32)
    by_shared = _SHARED_PER_SM // (shared_bytes + _SHARED_RESERVED_PER_BLOCK)
    return max(0, min(by_registers, by_threads, by_shared, _BLOCKS_PER_SM))


def _driver_blocks_per_sm(function: int, block_dim: int) -> int | None:
    """cuOccupancyMaxActiveBlocksPerMultiprocessor of a CUfunction, or None without the driver."""
    try:
        cuda = ctypes.CDLL("libcuda.so.1")
    except OSError:
        return None
    blocks = ctypes.c_int(0)
    status = cuda.cuOccupancyMaxActiveBlocksPerMultiprocessor(
        ctypes.byref(blocks), ctypes.c_void_p(function), ctypes.c_int(block_dim), ctypes.c_size_t(0))
    return int(blocks.value) if status == 0 else None


def kernel_report(kernels: dict[str, tuple[wp.Kernel, int]], device) -> dict[str, dict]:
    """Per label of ``kernels`` (label -> (kernel, block_dim it is launched with)): ``block_dim``,
    ``registers`` per thread, ``local_bytes`` per thread (spills), ``shared_bytes`` of static shared
    memory per block, ``blocks_per_sm`` (the driver's occupancy query; the estimate of
    :func:`estimated_blocks_per_sm` where the query fails) and ``warps_per_sm`` (of 64). Loads the
    kernels' modules if they are not yet. Empty on the CPU."""
    device = wp.get_device(device)
    if not device.is_cuda:
        return {}
    # Warp's public call gives registers and local memory; the CUfunction for the shared memory and
    # the occupancy query comes from its module (Warp's internals: only this report depends on them).
    from warp._src.context import runtime

    report = {}
    for label, (kernel, block_dim) in kernels.items():
        props = wp.get_cuda_kernel_properties(kernel, device, block_dim=block_dim)
        entry = {"kernel": kernel.key, "block_dim": int(block_dim), "registers": int(props["register_count"]),
                 "local_bytes": int(props["local_memory_size"])}
        shared, blocks = 0, None
        try:
            module_exec = kernel.module.load(device, block_dim)
            function = module_exec._get_forward_cuda_kernel(kernel)
            shared = int(runtime.core.wp_cuda_get_kernel_static_shared_memory(device.context, function))
            blocks = _driver_blocks_per_sm(function, block_dim)
        except (AttributeError, RuntimeError, TypeError):
            pass
        entry["shared_bytes"] = shared
        entry["blocks_per_sm_source"] = "driver" if blocks is not None else "estimate"
        if blocks is None:
            blocks = estimated_blocks_per_sm(entry["registers"], block_dim, shared)
        entry["blocks_per_sm"] = int(blocks)
        entry["warps_per_sm"] = int(blocks) * -(-int(block_dim) // 32)
        report[label] = entry
    return report
