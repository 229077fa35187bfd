#!/usr/bin/env bash
# Build FMUComplianceChecker from source and run it on the project's four FMUs (not part of CI).
#
#   tools/compliance_check.sh [FMU ...]        (default: build/*.fmu; run `make fmu` first)
#
# It clones the checker (github.com/modelica-tools/FMUComplianceChecker) and the FMI Library it
# is built on (github.com/modelon-community/fmi-library, tag 2.0.3, the version the checker's own
# CMakeLists asks for) into $WORK (default: .compliance/ in the repository), builds FMIL with
# cmake and the checker with cc, then checks each FMU in a clean environment: no LD_PRELOAD, no
# PYTHONPATH, no virtual environment on PATH. It prints the checker's summary line per FMU and
# exits non-zero unless every FMU has 0 warnings and 0 errors.
#
# Offline: set CHECKER_GIT and FMIL_GIT to local clones (any git URL or path works).
# Other settings: STEP (communication step, default 1e-3 s), STOP (stop time, default 0.1 s).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
WORK="${WORK:-$ROOT/.compliance}"
CHECKER_GIT="${CHECKER_GIT:-https://github.com/modelica-tools/FMUComplianceChecker.git}"
FMIL_GIT="${FMIL_GIT:-https://github.com/modelon-community/fmi-library.git}"
FMIL_TAG="${FMIL_TAG:-2.0.3}"
STEP="${STEP:-1e-3}"
STOP="${STOP:-0.1}"
CC="${CC:-cc}"
CHECKER="$WORK/fmuCheck.linux64"

build_checker() {
    mkdir -p "$WORK"
    [ -d "$WORK/checker" ] || git clone --quiet --depth 1 "$CHECKER_GIT" "$WORK/checker"
    [ -d "$WORK/fmil" ] || git clone --quiet --depth 1 --branch "$FMIL_TAG" "$FMIL_GIT" "$WORK/fmil"
    echo "building FMI Library $FMIL_TAG ..." >&2
    cmake -S "$WORK/fmil" -B "$WORK/fmil-build" -DCMAKE_BUILD_TYPE=Release \
        -DFMILIB_INSTALL_PREFIX="$WORK/fmil-install" -DFMILIB_BUILD_STATIC_LIB=ON \
        -DFMILIB_BUILD_SHARED_LIB=OFF -DFMILIB_BUILD_TESTS=OFF -DFMILIB_GENERATE_DOXYGEN_DOC=OFF \
        -DFMILIB_GENERATE_BUILD_STAMP=OFF -DFMILIB_FMI_PLATFORM=linux64 \
        -DCMAKE_POLICY_VERSION_MINIMUM=3.5 >"$WORK/fmil-cmake.log" 2>&1 \
        || { tail -30 "$WORK/fmil-cmake.log"; exit 1; }
    cmake --build "$WORK/fmil-build" -j 2 >"$WORK/fmil-build.log" 2>&1 \
        || { tail -30 "$WORK/fmil-build.log"; exit 1; }
    cmake --install "$WORK/fmil-build" >>"$WORK/fmil-build.log" 2>&1
    echo "building the checker ..." >&2
    local src="$WORK/checker" version
    version="$(git -C "$src" rev-parse --short HEAD)"
    printf '#define FMUCHK_VERSION "git-%s"\n#define FMIL_VERSION "%s"\n' "$version" "$FMIL_TAG" \
        >"$WORK/fmu_checker_version.h"
    "$CC" -O2 -w -I"$src/include" -I"$src/include/Common" -I"$WORK/fmil-install/include" -I"$WORK" \
        "$src"/src/Common/fmuChecker.c "$src"/src/FMI1/*.c "$src"/src/FMI2/*.c \
        "$WORK/fmil-build/libfmilib.a" -ldl -lm -o "$CHECKER"
}

[ -x "$CHECKER" ] || build_checker

if [ "$#" -eq 0 ]; then
    set -- "$ROOT"/build/*.fmu
fi
status=0
for fmu in "$@"; do
    log="$WORK/$(basename "$fmu" .fmu).log"
    # a clean environment: what a user of another FMI tool has
    env -i HOME="$HOME" PATH=/usr/bin:/bin "$CHECKER" -h "$STEP" -s "$STOP" -l 3 \
        -o "$WORK/$(basename "$fmu" .fmu).csv" "$fmu" >/dev/null 2>"$log" || true
    # the summary: "FMU reported: N warning(s) and error(s)", "Checker reported: W Warning(s) E Error(s)"
    fmu_n="$(grep -A1 "^FMU reported:" "$log" | grep -oE "[0-9]+ warning" | grep -oE "[0-9]+" || true)"
    chk_w="$(grep -A2 "^Checker reported:" "$log" | grep -oE "[0-9]+ Warning" | grep -oE "[0-9]+" || true)"
    chk_e="$(grep -A2 "^Checker reported:" "$log" | grep -oE "[0-9]+ Error" | grep -oE "[0-9]+" || true)"
    if [ -z "$chk_w" ] || [ -z "$chk_e" ]; then
        echo "$(basename "$fmu"): no summary (see $log)"
        status=1
        continue
    fi
    echo "$(basename "$fmu"): checker ${chk_w} warning(s), ${chk_e} error(s); FMU reported ${fmu_n:-?}" \
         "warning(s) and error(s); $(($(wc -l <"$WORK/$(basename "$fmu" .fmu).csv") - 1)) result rows"
    [ "$chk_w" = 0 ] && [ "$chk_e" = 0 ] && [ "${fmu_n:-1}" = 0 ] || status=1
done
exit "$status"
