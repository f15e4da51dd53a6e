#!/bin/sh
# Behaviour unchanged (issue 37): runs each command of a list with two builds of the tool, one after the
# other in the same scratch folder, and compares what a user sees: stdout, stderr, the exit code, and every
# file the command wrote (byte for byte). Prints "same NAME" or the differences, and exits 1 on any.
#   tools/behaviour_diff.sh OLD_BALLCAL NEW_BALLCAL LIST
# LIST holds one case a line, "NAME|COMMAND": COMMAND is run by sh from the scratch folder with $B the tool,
# its output folder (if any) under out/ (cleared before each run), $R the repository. Lines starting with #
# are skipped.
# Inputs the cases read are made first by the lines starting "setup|" (run once, with NEW_BALLCAL).
old=$1 new=$2 list=$3
R=$(cd "$(dirname "$0")/.." && pwd); export R # the repository, for the inputs it holds (scenes)
[ -x "$old" ] && [ -x "$new" ] && [ -f "$list" ] || { echo "usage: $0 OLD_BALLCAL NEW_BALLCAL LIST" >&2; exit 2; }
old=$(cd "$(dirname "$old")" && pwd)/$(basename "$old")
new=$(cd "$(dirname "$new")" && pwd)/$(basename "$new")
list=$(cd "$(dirname "$list")" && pwd)/$(basename "$list")
w=$(mktemp -d "${TMPDIR:-/tmp}/ballcal-bdiff.XXXXXX") || exit 2
trap 'rm -rf "$w"' EXIT INT TERM
cd "$w" || exit 2
grep '^setup|' "$list" | cut -d'|' -f2- | while IFS= read -r c; do
    B=$new sh -c "$c" < /dev/null > setup.log 2>&1 || { echo "setup failed: $c"; tail -3 setup.log; }
done
bad=0
run() { # run TAG COMMAND: into $w/TAG.{out,err,rc} and TAG.files (name and checksum of each file under out/)
    rm -rf out && mkdir out
    B=$2 sh -c "$3" < /dev/null > "$1.out" 2> "$1.err"
    echo $? > "$1.rc"
    (cd out && find . -type f | sort | xargs -r sha256sum) > "$1.files"
}
grep -v '^#' "$list" | grep -v '^setup|' | grep '|' | while IFS='|' read -r name cmd; do
    run old "$old" "$cmd"
    run new "$new" "$cmd"
    d=
    for k in out err rc files; do
        # the tool's own path may appear in messages: compared as "$B"
        sed "s|$old|\$B|g" "old.$k" > "o.$k"
        sed "s|$new|\$B|g" "new.$k" > "n.$k"
        cmp -s "o.$k" "n.$k" || d="$d $k"
    done
    if [ -z "$d" ]; then
        echo "same $name (exit $(cat new.rc), $(wc -l < new.files) files, $(wc -l < new.out) + $(wc -l < new.err) lines)"
    else
        echo "DIFFERENT $name:$d"
        for k in $d; do diff "o.$k" "n.$k" | head -10 | sed 's/^/    /'; done
        echo x >> "$w/bad"
    fi
done
[ ! -f "$w/bad" ]
