#!/bin/sh
# Memory footprint of a generated controller on the Cortex-M4F: text/data/bss of each object,
# the stack of each function (-fstack-usage), sizeof(<prefix>_state) and the instructions of the step.
#   codegen/footprint.sh GENERATED_DIR [PREFIX]
set -eu
gen=$(cd "$1" && pwd)
p=${2:-lqrdob}
cc=${CC:-arm-none-eabi-gcc}
tools=${cc%gcc}
flags="-std=c99 -pedantic -Wall -Wextra -Werror -O2 -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard"
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for f in "$p" "${p}_core"; do
    (cd "$out" && $cc $flags -fstack-usage -I"$gen" -c "$gen/$f.c" -o "$f.o")
done
echo "== $cc $flags"
echo "== ${tools}size"
(cd "$out" && ${tools}size "$p.o" "${p}_core.o")
echo "== of that, what the API needs (nm -S; the rest is CasADi's metadata API, dropped by -Wl,--gc-sections"
echo "   when compiled with -ffunction-sections -fdata-sections)"
total=0
for line in $(${tools}nm -S --defined-only "$out/$p.o" "$out/${p}_core.o" | awk '{print $4 "=" $2}'); do
    name=${line%%=*}
    case $name in
    "${p}_init"|"${p}_step"|"${p}_step_params"|"${p}_d_hat"|"${p}_core"|"${p}_params_default")
        bytes=$((0x${line#*=})); total=$((total + bytes)); printf '   %-24s %4d\n' "$name" "$bytes";;
    esac
done
printf '   %-24s %4d bytes\n' total "$total"
echo "== stack (bytes, -fstack-usage)"
cat "$out"/*.su | sed 's|.*/||' | grep -E ":(${p}_step|${p}_step_params|${p}_core|${p}_init|${p}_d_hat)\s"
printf '#include "%s.h"\nchar state_size[sizeof(%s_state)];\n' "$p" "$p" > "$out/sz.c"
(cd "$out" && $cc $flags -I"$gen" -c sz.c -o sz.o)
echo "== sizeof(${p}_state) = $((0x$(${tools}nm -S "$out/sz.o" | awk '/state_size/{print $2}'))) bytes"
echo "== instructions (static count, objdump)"
for fn in "${p}_step" "${p}_step_params" "${p}_core"; do
    n=$(${tools}objdump -d --no-show-raw-insn "$out/$p.o" "$out/${p}_core.o" \
        | awk -v fn="<$fn>:" '$2==fn{f=1;next} /^$/{f=0} f&&/^ +[0-9a-f]+:/{n++} END{print n+0}')
    [ "$n" -gt 0 ] && echo "$fn: $n"
done
echo "== double-precision helpers and f64 instructions (expect none for --real float)"
${tools}nm -u "$out/$p.o" "$out/${p}_core.o" | grep -c "__aeabi_d" || true
${tools}objdump -d "$out/$p.o" "$out/${p}_core.o" | grep -c "\.f64" || true
