#!/usr/bin/env bash
# The runtime half of .devdeps (../shared/tools/device-deps.sh): only the
# shared libraries that prebuilt programs load (perf/prebuild.sh), without
# the headers and CMake files a build needs (CGAL, Boost, Eigen: most of
# its 26 MB). About 11 MB, so prebuilt programs, their libraries and a
# run's checkpoints fit one device call's 64 MiB. Carry .devdeps-runtime in
# place of .devdeps; perf/device-run.sh sources whichever is there.
#   perf/devdeps-runtime.sh [from (.devdeps)] [to (.devdeps-runtime)]
set -euo pipefail
cd "$(dirname "$0")/.."
from=${1:-.devdeps} to=${2:-.devdeps-runtime}
[[ -f $from/deps.tar.xz && -f $from/env.sh ]] ||
  { echo "devdeps-runtime: $from has no deps.tar.xz and env.sh (make it with ../shared/tools/device-deps.sh $from)" >&2; exit 1; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
tar -C "$work" -xJf "$from/deps.tar.xz"
libs=usr/lib/x86_64-linux-gnu
[[ -d $work/$libs ]] || { echo "devdeps-runtime: $from/deps.tar.xz holds no $libs" >&2; exit 1; }
# the libraries and their soname links; nothing else
(cd "$work" && find "$libs" -maxdepth 1 \( -type f -o -type l \) -name '*.so*' | sort >"$work/keep")
mkdir -p "$to.tmp"
tar -C "$work" -cJf "$to.tmp/deps.tar.xz" -T "$work/keep"
cp "$from/env.sh" "$to.tmp/"
rm -rf "$to" && mv "$to.tmp" "$to"
echo "$to: $(wc -l <"$work/keep") libraries, $(du -sh "$to" | cut -f1)"
