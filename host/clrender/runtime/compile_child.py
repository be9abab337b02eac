"""OpenCL builds in a child process, so that a compiler crash kills the
child and not the user's process.

PoCL's compiler (LLVM) aborts the whole process on some inputs (on an AVX-512
Zen 4 CPU, LLVM 14 cannot select the instructions of PoCL's 16-wide
built-ins).  The parent writes a job as a JSON file; the child
builds the program (so PoCL's and pyopencl's on-disk caches then serve the
parent), creates every kernel, and for a width probe launches it and checks
it against numpy.  It answers one JSON line on standard output.  A child that
dies by a signal or an abort is a `CompilerCrash` in the parent.

    python -m clrender.runtime.compile_child job.json
"""

import json
import os
import signal
import subprocess
import sys
import tempfile

import numpy as np

from ..errors import ClrenderError

PROBE_KERNEL = "probe_builtins"
PROBE_ITEMS = 64


class CompilerCrash(ClrenderError):
    """The OpenCL compiler killed the child that built `program`."""

    def __init__(self, program, reason, output, message=None):
        self.program = program
        self.reason = reason
        self.compiler_output = output
        super().__init__(message or f"the OpenCL compiler crashed ({reason}) building {program}")


def exit_reason(returncode):
    if returncode < 0:
        try:
            return signal.Signals(-returncode).name
        except ValueError:
            return f"signal {-returncode}"
    return f"exit {returncode}"


def child_command():
    """The command line of the child, before the job file (tests replace it
    to make one crash)."""
    return [sys.executable, "-m", "clrender.runtime.compile_child"]


class ChildBuild:
    """A job (a dict) running in a child process; `answer()` waits for it.
    The job goes in a file, so that the child starts on it at once while
    the caller goes on (the BVH builds while the child compiles)."""

    def __init__(self, job, program, timeout=None, memory_limit=None):
        self.program = program
        self.timeout = timeout
        with tempfile.NamedTemporaryFile("w", suffix=".json", prefix="clrender-build-", delete=False) as f:
            json.dump(job, f)
        self.job_file = f.name
        self.process = subprocess.Popen(child_command() + [self.job_file], stdin=subprocess.DEVNULL,
                                        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                        env=dict(os.environ, PYOPENCL_COMPILER_OUTPUT="0"),
                                        preexec_fn=_address_space_limit(memory_limit))

    def answer(self):
        """{"ok": true}; {"ok": false, "compile_error": log} for an ordinary
        compile error (the caller reports it as it always has); {"ok": false,
        "error": why} where the compiler failed without dying; or
        CompilerCrash where the child died without an answer."""
        try:
            out, err = self.process.communicate(timeout=self.timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            out, err = self.process.communicate()
            raise CompilerCrash(self.program, f"no answer in {self.timeout:.0f} s", err) from None
        finally:
            os.unlink(self.job_file)
        lines = out.strip().splitlines() if self.process.returncode == 0 else []
        try:
            return json.loads(lines[-1])
        except (IndexError, ValueError):
            raise CompilerCrash(self.program, exit_reason(self.process.returncode), err + out) from None


def _address_space_limit(limit):
    """A preexec_fn capping the child's address space at `limit` bytes
    (None: no cap; not on systems without the resource module)."""
    try:
        import resource
    except ImportError:
        return None
    if limit is None:
        return None
    return lambda: resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


def probe_input():
    """The probe's inputs: values in [1, 2), where every built-in it calls is defined."""
    return np.linspace(1.0, 2.0, PROBE_ITEMS * 16, endpoint=False, dtype=np.float32)


def probe_expected(x):
    """What probe_builtins computes, in float64 (width_probe.cl)."""
    x = x.astype(np.float64)
    f = (np.sqrt(x) + 1 / np.sqrt(x) + np.sin(x) + np.cos(x) + np.abs(x) + np.minimum(x, 1.5)
         + np.maximum(x, 1.5) + x * x + x + np.floor(x) + np.clip(x, 1.25, 1.75) + np.exp(x) + np.log(x))
    scaled = (x.astype(np.float32) * np.float32(1000.0)).astype(np.uint64)
    hashed = ((scaled * 0x9E3779B9) >> 32).astype(np.float64)
    return f, f + np.where(x > 1.5, hashed, 0.0)


def _probe(context, program, width):
    import pyopencl as cl
    queue = cl.CommandQueue(context)
    x = probe_input()[:PROBE_ITEMS * width]
    flags = cl.mem_flags
    x_buf = cl.Buffer(context, flags.READ_ONLY | flags.COPY_HOST_PTR, hostbuf=x)
    out = np.empty_like(x)
    sums = np.empty(x.shape, np.float64)
    out_buf = cl.Buffer(context, flags.WRITE_ONLY, out.nbytes)
    sums_buf = cl.Buffer(context, flags.WRITE_ONLY, sums.nbytes)
    cl.Kernel(program, PROBE_KERNEL)(queue, (PROBE_ITEMS,), (1,), x_buf, out_buf, sums_buf)
    cl.enqueue_copy(queue, out, out_buf)
    cl.enqueue_copy(queue, sums, sums_buf)
    queue.finish()
    f, wide = probe_expected(x)
    worst = float(np.max(np.abs(out - f) / np.abs(f)))
    if not np.all(np.isfinite(out)) or worst > 1e-5 or not np.allclose(sums, wide, rtol=1e-6):
        return {"ok": False, "error": f"wrong lanes (relative error {worst:.2g})"}
    return {"ok": True}


def main():
    import pyopencl as cl
    with open(sys.argv[1]) as f:
        job = json.load(f)
    platform_index, device_index = job["device"]
    device = cl.get_platforms()[platform_index].get_devices()[device_index]
    context = cl.Context([device])
    program = cl.Program(context, job["source"])
    try:
        program.build(options=job["options"])
    except cl.Error as exc:
        # The compiler's log says why ("unknown target CPU"); pyopencl's message may not hold it.
        log = program.get_build_info(device, cl.program_build_info.LOG).strip()
        answer = {"ok": False, "compile_error": log or str(exc)}
    else:
        try:
            program.all_kernels()
        except cl.Error as exc:
            # PoCL's code generation failed after a build that succeeded.
            answer = {"ok": False, "error": f"no kernels after the build: {exc}"}
        else:
            answer = _probe(context, program, job["probe_width"]) if job.get("probe_width") else {"ok": True}
    print(json.dumps(answer), flush=True)
    # PoCL may abort while tearing down its LLVM context; the answer is out.
    os._exit(0)


if __name__ == "__main__":
    main()
