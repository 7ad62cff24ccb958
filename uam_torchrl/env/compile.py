"""torch.compile for the simulator's pure-tensor phases (``env.compile``).

A step runs two compiled phases around the passenger arrivals (a random, data-dependent number of
draws: always eager): ``_fly`` (``_spend_energy``, ``_move``, ``_alight``) before them, ``_finish``
(``_board``, ``_geometry``, ``_check_safety``, ``_count``, ``_reward``, ``_observation``) after; a
reset ends with ``_restart`` (geometry, reward potential, observation). The tensor phases have fixed
shapes, so each compiles to one graph per configuration, and Inductor's C++ code fuses their
hundreds of small element-wise operations into a few loops. Inductor's default CPU flags keep
IEEE arithmetic (no unsafe math, no contraction), so a compiled step gives the same bits as the
eager one (tests/test_compile.py checks it on seeded rollouts).
"""

from __future__ import annotations

import functools
import shutil
import warnings

import torch

# Auto compiles where it pays back at once. The compiled step was faster at every size measured
# (bench/env_throughput.py, docs/performance.md), but compiling takes 20-30 s in a process with a
# cold cache: a 64-environment training run saves about that much over its whole collection.
AUTO_MIN_ENVS = 1024
# Scalar C++ loops (simdlen 1): Inductor's vectorized CPU code for these rows of 4 to 41 entries
# (masked gathers, lane-by-lane fallbacks) measured slower than the eager step, the scalar loops
# 1.7x faster. simdlen is read per compile; `cpp.vec_isa_ok` would be cached for the whole
# process and also turn off vectorization of the user's own compiled models.
INDUCTOR_OPTIONS = {"cpp.simdlen": 1}


def unavailable_reason(device: torch.device) -> str | None:
    """Why torch.compile cannot run the simulator on ``device`` here, or None when it can."""
    import torch._dynamo

    if not torch._dynamo.is_dynamo_supported():
        return "torch.compile does not support this Python version"
    if device.type == "cpu":
        import torch._inductor.config as inductor_config

        compiler = inductor_config.cpp.cxx[-1] if inductor_config.cpp.cxx else "g++"
        if shutil.which(compiler) is None and shutil.which("c++") is None:
            return f"no C++ compiler ({compiler!r}, 'c++') is on PATH for Inductor's CPU code"
        return None
    if device.type == "cuda":
        from torch.utils._triton import has_triton

        return None if has_triton() else "Triton is not installed (Inductor's GPU code needs it)"
    return f"the simulator is compiled only on CPU and CUDA, not on {device.type!r}"


def resolve(requested: bool | None, device: torch.device, num_envs: int) -> bool:
    """Whether to compile: ``requested`` True or False, or None (auto: on a CPU from AUTO_MIN_ENVS
    environments up). An explicit True that cannot be met warns with the reason and runs eager."""
    reason = unavailable_reason(device) if requested is not False else None
    if requested is None:
        return reason is None and device.type == "cpu" and num_envs >= AUTO_MIN_ENVS
    if requested and reason is not None:
        warnings.warn(f"env.compile=true: {reason}; the simulator runs its eager step instead", stacklevel=3)
        return False
    return bool(requested)


@functools.cache
def compiled(method):
    """``method`` (a function of the simulator class) compiled as one graph; cached per function, so
    environments of the same configuration share the compiled code."""
    return torch.compile(method, dynamic=False, fullgraph=True, options=INDUCTOR_OPTIONS)


def compile_errors() -> tuple[type[BaseException], ...]:
    """The exceptions by which torch.compile reports that it could not compile (not bugs of the step)."""
    import torch._dynamo.exc

    errors: list[type[BaseException]] = [torch._dynamo.exc.TorchDynamoException]
    try:
        from torch._inductor.exc import InductorError

        errors.append(InductorError)
    except ImportError:
        pass
    return tuple(errors)
