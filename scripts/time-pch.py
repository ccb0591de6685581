#!/usr/bin/env python3
"""CPU seconds to compile the sources that skip the precompiled LibTorch header, with and without it.

    python3 scripts/time-pch.py [BUILD]      (default build; configured with
                                               -DCMAKE_EXPORT_COMPILE_COMMANDS=ON)

cmake/octb_pch.cmake leaves the precompiled header out of every source that
includes no LibTorch header. This compiles each such source of the core, the
plugins and the command line twice, as the build does now and with its
target's precompiled header forced back in, and prints the user CPU seconds of
each and the totals. Writes only to a temporary file.
"""
import json
import os
import resource
import shlex
import subprocess
import sys
import tempfile


def cpu(cmd, cwd):
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_utime
    p = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_utime - before, p


def main(argv):
    build = os.path.abspath(argv[1] if len(argv) > 1 else "build")
    db = os.path.join(build, "compile_commands.json")
    if not os.path.exists(db):
        print(f"time-pch: {db} is missing: cmake -S . -B {build} -DCMAKE_EXPORT_COMPILE_COMMANDS=ON",
              file=sys.stderr)
        return 2
    src = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    core_pch = os.path.join(build, "CMakeFiles/octbench_core.dir/cmake_pch.hxx")
    plugin_pch = os.path.join(build, "plugins/CMakeFiles/octb_plugin_pch.dir/cmake_pch.hxx")
    out = tempfile.NamedTemporaryFile(suffix=".o", delete=False).name
    totals = [0.0, 0.0]
    try:
        for e in json.load(open(db)):
            f = os.path.relpath(e["file"], src)
            if not f.startswith(("harness/", "plugins/")) or "cmake_pch" in e["command"]:
                continue  # tests and benchmarks, and the sources that keep the header
            args = shlex.split(e["command"])
            args[args.index("-o") + 1] = out
            pch = core_pch if f.startswith("harness/core/") else plugin_pch
            with_pch = args[:1] + ["-Winvalid-pch", "-include", pch] + args[1:]
            t_without, p1 = cpu(args, e["directory"])
            t_with, p2 = cpu(with_pch, e["directory"])
            if p1.returncode or p2.returncode:
                print(f"time-pch: {f} did not compile:\n{p1.stderr}{p2.stderr}", file=sys.stderr)
                return 1
            totals[0] += t_without
            totals[1] += t_with
            print(f"{f}: {t_without:.1f} s without, {t_with:.1f} s with the precompiled header",
                  flush=True)
    finally:
        os.unlink(out)
    print(f"total: {totals[0]:.1f} s without, {totals[1]:.1f} s with "
          f"({totals[1] / max(totals[0], 1e-9):.2f}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
