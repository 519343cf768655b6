"""CUDA graph capture that can fail safely, shared by the env's phases and the graphed PPO act / update.

Why: when something in a capture is not capturable (a host sync, e.g. the ``std >= 0`` check of ``torch.normal``
with a tensor std, which calls ``.item()`` in torch 2.11), ``torch.cuda.graph.__exit__`` raises from ``capture_end`` before it
undoes two things. The current stream stays torch's capture stream, which is not ordered with the legacy default
stream that Warp's launches share, so an eager fallback would race the simulation. And the device's default
generator stays in capture mode, so every later random op raises "Offset increment outside graph capture
encountered unexpectedly" (seen on an H200 with torch 2.11). ``capture`` undoes both and
returns the error, with the op that broke the capture (the masked original) in its message.
"""

from __future__ import annotations

from contextlib import contextmanager

import torch


@contextmanager
def side_stream(device: torch.device):
    """Run the body on a fresh CUDA stream ordered after, and then before, the current one: CUDA graph capture wants
    the eager warm-up of what it records on a side stream."""
    side = torch.cuda.Stream(device)
    side.wait_stream(torch.cuda.current_stream(device))
    with torch.cuda.stream(side):
        yield
    torch.cuda.current_stream(device).wait_stream(side)


def capture(graph: torch.cuda.CUDAGraph, fn, device: torch.device) -> Exception | None:
    """Record ``fn()`` into ``graph``. None on success; on failure the error, with the stream and the generator
    restored so that running ``fn`` eagerly afterwards is safe."""
    device = torch.device(device)
    stream = torch.cuda.current_stream(device)
    try:
        with torch.cuda.graph(graph):
            fn()
    except Exception as err:  # noqa: BLE001 - the caller falls back to eager and says so
        torch.cuda.set_stream(stream)
        _release_generator(device)
        cause = err.__context__  # the op that invalidated the capture; capture_end's error replaced it
        if cause is not None and cause is not err:
            return RuntimeError(f"{type(err).__name__}: {err} (first: {type(cause).__name__}: {cause})")
        return err
    return None


def _release_generator(device: torch.device) -> None:
    """Give the default generator of ``device`` a fresh state, same seed and offset, not in capture mode."""
    index = device.index if device.index is not None else torch.cuda.current_device()
    gen = torch.cuda.default_generators[index]
    try:
        gen.graphsafe_set_state(gen.clone_state())
    except RuntimeError:  # torch rejected the swap: the eager fallback's first random op will raise, not run wrong
        pass
