#!/bin/sh
# The Python module's tests (pytest) on the sanitized module that make test installs into
# build/test/prefix. The interpreter is not built with ASan, so the runtime is preloaded; CPython's
# own allocations at exit are not leaks of ours (detect_leaks=0). libstdc++ is preloaded with it: the
# interpreter does not link it, and ASan must find __cxa_throw at start to intercept C++ exceptions.
here=$(cd "$(dirname "$0")/../.." && pwd)
cd "$here" || exit 2
log=build/test/pytest.log
PYTHONPATH="$here/build/test/prefix/lib/python3/dist-packages" LD_PRELOAD="$(gcc -print-file-name=libasan.so) $(gcc -print-file-name=libstdc++.so.6)" \
    ASAN_OPTIONS=detect_leaks=0 /usr/bin/python3 -m pytest -q -p no:cacheprovider tests/python > $log 2>&1
rc=$?
cat $log
passed=$(grep -o '[0-9][0-9]* passed' $log | tail -1 | cut -d' ' -f1)
failed=$(grep -o '[0-9][0-9]* failed' $log | tail -1 | cut -d' ' -f1)
if [ $rc -ne 0 ]; then
    echo "[  FAILED  ] ${failed:-1} test(s)."
    exit 1
fi
echo "[  PASSED  ] ${passed:-0} test(s)."
