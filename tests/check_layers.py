#!/usr/bin/env python3
"""Fails when a file of a lower layer includes a header of a higher layer.

Layers, lowest first (a file may include headers of its own layer and of
the layers below it):

  core < geom < maps < obs < env < backends < learn/eval < front ends

  core        runtime/core
  geom        runtime/geom
  maps        runtime/maps
  obs         runtime/obs
  env         runtime/env
  backends    runtime/cpu, runtime/backend, kernels
  learn/eval  runtime/learn, runtime/eval, runtime/tensors, runtime/render
  front ends  bindings, samples

Quoted includes are resolved as the build resolves them: next to the
including file, then under runtime/, then under kernels/. Angle-bracket
includes (system and third-party headers) are not checked.

Usage: check_layers.py [ROOT]   (default: the repository holding this script)
Exit status 0 when every include points down or sideways, 1 otherwise, with
one line per offending include: file:line: layer includes header (layer).

check_layers.py --self-test checks the checker: in a temporary tree it must
pass downward and sideways includes and report an upward one (CTest runs
both).
"""
import os
import re
import sys
import tempfile

LAYERS = ["core", "geom", "maps", "obs", "env", "backends", "learn/eval", "front ends"]
FOLDERS = {
    "runtime/core": "core",
    "runtime/geom": "geom",
    "runtime/maps": "maps",
    "runtime/obs": "obs",
    "runtime/env": "env",
    "runtime/cpu": "backends",
    "runtime/backend": "backends",
    "kernels": "backends",
    "runtime/learn": "learn/eval",
    "runtime/eval": "learn/eval",
    "runtime/tensors": "learn/eval",
    "runtime/render": "learn/eval",
    "bindings": "front ends",
    "samples": "front ends",
}
SOURCE_SUFFIXES = (".h", ".hpp", ".cuh", ".cpp", ".cu", ".cc")
INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"')
SEARCH_ROOTS = ["runtime", "kernels"]


def layer_of(rel):
    """The layer of a repository-relative path, or None outside the layers."""
    rel = rel.replace(os.sep, "/")
    best = None
    for folder, layer in FOLDERS.items():
        if rel == folder or rel.startswith(folder + "/"):
            if best is None or len(folder) > len(best[0]):
                best = (folder, layer)
    return best[1] if best else None


def resolve(root, including_rel, name):
    """The repository-relative path an include names, or None if not in the tree."""
    candidates = [os.path.join(os.path.dirname(including_rel), name)]
    candidates += [os.path.join(r, name) for r in SEARCH_ROOTS]
    for c in candidates:
        c = os.path.normpath(c)
        if os.path.isfile(os.path.join(root, c)):
            return c
    return None


def violations(root):
    found = []
    for folder in sorted(FOLDERS):
        base = os.path.join(root, folder)
        for dirpath, dirnames, filenames in os.walk(base):
            dirnames.sort()
            for fn in sorted(filenames):
                if not fn.endswith(SOURCE_SUFFIXES):
                    continue
                rel = os.path.relpath(os.path.join(dirpath, fn), root)
                own = layer_of(rel)
                with open(os.path.join(root, rel), encoding="utf-8", errors="replace") as f:
                    for number, line in enumerate(f, 1):
                        m = INCLUDE.match(line)
                        if not m:
                            continue
                        target = resolve(root, rel, m.group(1))
                        if target is None:
                            continue
                        theirs = layer_of(target)
                        if theirs is None:
                            continue
                        if LAYERS.index(theirs) > LAYERS.index(own):
                            found.append("%s:%d: %s includes %s (%s)" % (rel, number, own, target, theirs))
    return found


def self_test():
    """0 when the checker passes a clean tree and reports an upward include."""
    def write(root, rel, text):
        path = os.path.join(root, rel)
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with open(path, "w", encoding="utf-8") as f:
            f.write(text)

    with tempfile.TemporaryDirectory(prefix="hexnav_check_layers_") as root:
        write(root, "runtime/core/vec2.h", "#pragma once\n")
        write(root, "runtime/env/batch_env.h", '#pragma once\n#include "core/vec2.h"\n')
        write(root, "runtime/obs/features.h", '#pragma once\n#include "core/vec2.h"\n#include <vector>\n')
        write(root, "kernels/observe.h", '#pragma once\n#include "obs/features.h"\n')
        write(root, "kernels/observe.cu", '#include "observe.h"\n#include "env/batch_env.h"\n')
        clean = violations(root)
        if clean:
            print("self-test: a clean tree was reported:\n  " + "\n  ".join(clean))
            return 1
        write(root, "runtime/obs/cpu_obs.h", '#pragma once\n#include "obs/features.h"\n#include "env/batch_env.h"\n')
        write(root, "runtime/core/hd.h", '#pragma once\n#include "../../kernels/observe.h"\n')
        found = violations(root)
        want = ["runtime/core/hd.h:2: core includes kernels/observe.h (backends)",
                "runtime/obs/cpu_obs.h:3: obs includes runtime/env/batch_env.h (env)"]
        if found != want:
            print("self-test: expected\n  " + "\n  ".join(want) + "\ngot\n  " + "\n  ".join(found))
            return 1
    print("self-test: the checker passes downward includes and reports upward ones")
    return 0


def main(argv):
    if len(argv) > 1 and argv[1] == "--self-test":
        return self_test()
    root = argv[1] if len(argv) > 1 else os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    found = violations(root)
    for v in found:
        print(v)
    if found:
        print("%d include(s) point up the layers (%s)" % (len(found), " < ".join(LAYERS)))
        return 1
    print("layers: every include points down or sideways (%s)" % " < ".join(LAYERS))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
