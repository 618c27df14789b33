#!/bin/sh
# Memory footprint of a generated controller on the Cortex-M4F: text/data/bss of the object, the size
# of every symbol, the stack of each function (-fstack-usage), sizeof(<prefix>_state) and the static
# instruction count of each function (literal-pool words excluded).
#   codegen/footprint.sh GENERATED_DIR [PREFIX]
set -eu
gen=$(cd "$1" && pwd)
p=${2:-lqrdob}
cc=${CC:-arm-none-eabi-gcc}
tools=${cc%gcc}
flags="-std=c99 -Wall -Wextra -Wpedantic -Wconversion -Wdouble-promotion -Wshadow -Wcast-qual -Wstrict-prototypes"
flags="$flags -Wmissing-prototypes -Werror -O2 -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard"
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
(cd "$out" && $cc $flags -fstack-usage -I"$gen" -c "$gen/$p.c" -o "$p.o")
echo "== $($cc --version | head -n 1)"
echo "== $flags"
echo "== ${tools}size"
(cd "$out" && ${tools}size "$p.o")
echo "== symbols (nm -S: every one is the API or its static helpers; there is no metadata API)"
total=0
for line in $(${tools}nm -S --defined-only "$out/$p.o" | awk 'NF == 4 {print $4 "=" $2}'); do
    name=${line%%=*}
    bytes=$((0x${line#*=})); total=$((total + bytes)); printf '   %-24s %4d\n' "$name" "$bytes"
done
printf '   %-24s %4d bytes\n' total "$total"
echo "== stack (bytes, -fstack-usage)"
cat "$out"/*.su | sed 's|.*/||'
printf '#include "%s.h"\nchar state_size[sizeof(%s_state)];\n' "$p" "$p" > "$out/sz.c"
(cd "$out" && $cc $flags -I"$gen" -c sz.c -o sz.o)
echo "== sizeof(${p}_state) = $((0x$(${tools}nm -S "$out/sz.o" | awk '/state_size/{print $2}'))) bytes"
echo "== instructions (static count, objdump; .word literal-pool entries are not instructions)"
${tools}objdump -d --no-show-raw-insn "$out/$p.o" | awk '
    /^[0-9a-f]+ <.*>:$/ {fn = substr($2, 2, length($2) - 3); next}
    /^ +[0-9a-f]+:/ && fn != "" {if ($0 ~ /\.(word|short|byte)/) pool[fn]++; else n[fn]++; if ($0 ~ /vcmpe?\./) cmp[fn]++}
    END {for (f in n) printf "%s: %d instructions, %d vcmp, %d literal words\n", f, n[f], cmp[f] + 0, pool[f] + 0}' | sort
echo "== double-precision helpers and f64 instructions (expect 0 and 0 for --real float)"
${tools}nm -u "$out/$p.o" | grep -c "__aeabi_d" || true
${tools}objdump -d "$out/$p.o" | grep -c "\.f64" || true
