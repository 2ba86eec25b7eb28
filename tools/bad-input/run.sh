#!/usr/bin/env bash
# Run every bad input of docs/bad-input.md against a built `tandem` and print
# the table's rows (markdown): the command, its exit code, its message, and
# whether a file was left behind. Usage, from the repository root:
#   cargo build -p tandem-cli && tools/bad-input/run.sh [path/to/tandem] > rows.md
set -u
T=$(realpath "${1:-target/debug/tandem}")
ROOT=$(pwd)
W=$(mktemp -d)
trap 'rm -rf "$W"' EXIT
cd "$W"
EX="$ROOT/cli/replay_examples"
TABLES="$ROOT/sim/data/default_forest.tdf"
S="$ROOT/scenarios"
W6='fx,fy,fz,tx,ty,tz'
V='stamp_ns,sequence,tracked,inliers,moving,flow_u,flow_v,direction,coherence'
C='stamp_ns,sequence,is_holding_object,arm_extended,palm_downward,held_at_end,force'
touch file
: > empty.csv
echo "$W6" > w-header.csv
printf '%s\n1,0,0,0,0,0\n# note\n2,0,inf,0,0,0\n' "$W6" > w-inf.csv
printf '%s\n1,x,0,0,0,0\n' "$W6" > w-text.csv
printf '%s\n1,0,0\n' "$W6" > w-short.csv
printf 'fx,fy,fz,tx,ty\n1,2,3,4,5\n' > w-column.csv
printf '%s\n1,0,0,0,0,0\n' "$W6" > w-good.csv
echo "$V" > v-header.csv
printf '%s\n1000,0,50,46,0,0,0,0,0.2\n1033,1,-5,46,0,0,0,0,0.2\n' "$V" > v-negative.csv
printf '%s\n1000,0,50,46,0,abc,0,0,0.2\n' "$V" > v-text.csv
printf 'stamp_ns,sequence\n1,2\n' > v-missing.csv
printf '%s\n1000,0,1,1,1,1,0.8\n2000,1,0.5,1,1,1,0.8\n' "$C" > c-fraction.csv
printf '%s\n1000,0,1,1,1,300,0.8\n' "$C" > c-range.csv
s() { printf 'name = "x"\nduration = 2.0\n%b' "$1" > "$2"; }
s '[plant]\nobject_mass = 1e300\n' mass.toml
s '[human]\nstiffness = [300.0, 1e9, 300.0, 5.0]\n' stiffness.toml
s '[human]\ntremor_frequency = 1e4\n' tremor.toml
s '[kernel.blend]\nkp = [1e12, 60.0, 60.0, 4.0]\n' kp.toml
s '[kernel.admittance]\nmass = [1.0, 2.0]\n' adm-len.toml
s '[kernel.admittance]\nmass = [1e9, 1.0, 1.0]\n' adm-range.toml
s '[vision]\nrate_hz = 1e5\n' vision.toml
s '[human]\nmas = 1\n' unknown.toml
printf 'name = "x"\nduration = 1e9\n' > duration.toml
O="$S/objects/box.toml"
o() { printf 'mass = 2.0\nfriction = 0.5\ncom = [0.0, 0.0]\noutline = [[-0.3, -0.2], [0.3, -0.2], [0.3, 0.2], [-0.3, 0.2]]\n[[contacts]]\npoint = [-0.1, -0.2]\n[[contacts]]\npoint = [0.1, -0.2]\n%b' "$1" > "$2"; }
o '' obj-good.toml
sed 's/mass = 2.0/mass = -2.0/' obj-good.toml > obj-mass.toml
sed 's/point = \[0.1, -0.2\]/point = [0.1, 0.0]/' obj-good.toml > obj-off.toml
sed 's/point = \[0.1, -0.2\]/point = [0.3, -0.2]/' obj-good.toml > obj-vertex.toml
sed 's/\[0.3, 0.2\], \[-0.3, 0.2\]/[-0.3, 0.2], [0.3, 0.2]/' obj-good.toml > obj-cross.toml
o '[[contacts]]\npoint = [0.0, 0.2]\nnormal = [0.0, -1.0]\n' obj-normal.toml
o 'colour = "red"\n' obj-unknown.toml
printf 'torque_limt = 3.0\n' > planner-unknown.toml
printf 'angle_step_deg = 7.0\n' > planner-step.toml

row() {
  local shown="$1"; shift
  local before after
  before=$(find . -type f | sort)
  "$T" "$@" > out.txt 2> err.txt
  local code=$?
  after=$(find . -type f ! -name out.txt ! -name err.txt | sort)
  local left="none"
  if [ "$(echo "$before" | grep -v -e '^./out.txt$' -e '^./err.txt$')" != "$after" ]; then
    left=$(comm -13 <(echo "$before") <(echo "$after") | tr '\n' ' ')
  fi
  local msg
  msg=$(grep -v '^\s*$' err.txt | grep -v '^\[' | head -8 | sed "s#$W/##g; s#$ROOT/##g" | tr '\n' ' ' | sed 's/|/\\|/g; s/ *$//')
  grep -q panicked err.txt && msg="PANIC: $msg"
  printf '| `%s` | %s | %s | %s |\n' "$shown" "$code" "$msg" "$left"
}

echo '| command | exit | message | left behind |'
echo '|---|---|---|---|'
# tandem replay forest
row "replay forest --input empty.csv" replay forest --tables "$TABLES" --input empty.csv --output o.csv
row "replay forest --input header-only.csv" replay forest --tables "$TABLES" --input w-header.csv --output o.csv
row "replay forest --input (inf at line 4) --leaves l.csv" replay forest --tables "$TABLES" --input w-inf.csv --output o.csv --leaves l.csv
row "replay forest --input (text in fy)" replay forest --tables "$TABLES" --input w-text.csv --output o.csv
row "replay forest --input (short row)" replay forest --tables "$TABLES" --input w-short.csv --output o.csv
row "replay forest --input (no tz column)" replay forest --tables "$TABLES" --input w-column.csv --output o.csv
row "replay forest --output /nonexistent/x.csv" replay forest --tables "$TABLES" --input w-good.csv --output /nonexistent/x.csv
row "replay forest --output FILE/x.csv" replay forest --tables "$TABLES" --input w-good.csv --output file/x.csv
row "replay forest --tables (a CSV)" replay forest --tables w-good.csv --input w-good.csv --output o.csv
row "replay forest --tables missing.tdf" replay forest --tables missing.tdf --input w-good.csv --output o.csv
# tandem replay trust
row "replay trust --input empty.csv" replay trust --input empty.csv --output o.csv
row "replay trust --input header-only.csv" replay trust --input v-header.csv --output o.csv
row "replay trust --input (tracked = -5)" replay trust --input v-negative.csv --output o.csv
row "replay trust --input (flow_u = abc)" replay trust --input v-text.csv --output o.csv
row "replay trust --input (missing columns)" replay trust --input v-missing.csv --output o.csv
row "replay trust --input missing.csv" replay trust --input missing.csv --output o.csv
row "replay trust --output /nonexistent/x.csv" replay trust --input "$EX/vision.csv" --output /nonexistent/x.csv
row "replay trust --output /proc/x.csv" replay trust --input "$EX/vision.csv" --output /proc/x.csv
row "replay trust --output . (a folder)" replay trust --input "$EX/vision.csv" --output .
row "replay trust --w-h 0.7" replay trust --input "$EX/vision.csv" --output o.csv --w-h 0.7
# tandem replay handover
row "replay handover --input empty.csv" replay handover --input empty.csv --output o.csv
row "replay handover --input (holding = 0.5)" replay handover --input c-fraction.csv --output o.csv
row "replay handover --input (held_at_end = 300)" replay handover --input c-range.csv --output o.csv
row "replay handover --observation-ratio 0" replay handover --input "$EX/cues.csv" --output o.csv --observation-ratio 0
# tandem run
row "run mass.toml ([plant] object_mass = 1e300)" run mass.toml --report rep
row "run stiffness.toml ([human] stiffness[1] = 1e9)" run stiffness.toml --report rep
row "run tremor.toml ([human] tremor_frequency = 1e4)" run tremor.toml --report rep
row "run kp.toml ([kernel.blend] kp[0] = 1e12)" run kp.toml --report rep
row "run adm-len.toml ([kernel.admittance] mass = [1, 2])" run adm-len.toml --report rep
row "run adm-range.toml ([kernel.admittance] mass[0] = 1e9)" run adm-range.toml --report rep
row "run vision.toml ([vision] rate_hz = 1e5)" run vision.toml --report rep
row "run duration.toml (duration = 1e9)" run duration.toml --report rep
row "run unknown.toml ([human] mas = 1)" run unknown.toml --report rep
row "run examples/planner/planner_demo.toml" run "$ROOT/examples/planner/planner_demo.toml" --report rep
row "run missing.toml" run missing.toml --report rep
row "run --report /proc/x" run "$S/handover.toml" --report /proc/x
row "run --report FILE/r" run "$S/handover.toml" --report file/r
row "run --max-seconds 0" run "$S/handover.toml" --max-seconds 0 --report rep
row "kernel --session mass.toml" kernel --session mass.toml
# tandem contact-plan
row "contact-plan --object missing.toml" contact-plan --object missing.toml --goal 90
row "contact-plan --object (mass = -2)" contact-plan --object obj-mass.toml --goal 90
row "contact-plan --object (a contact 0.2 m off the outline)" contact-plan --object obj-off.toml --goal 90
row "contact-plan --object (a contact on a vertex, no normal)" contact-plan --object obj-vertex.toml --goal 90
row "contact-plan --object (crossing edges)" contact-plan --object obj-cross.toml --goal 90
row "contact-plan --object (a normal into the object)" contact-plan --object obj-normal.toml --goal 90
row "contact-plan --object (unknown key colour)" contact-plan --object obj-unknown.toml --goal 90
row "contact-plan --goal 45 (30° steps)" contact-plan --object "$O" --goal 45
row "contact-plan --goal 720" contact-plan --object "$O" --goal 720
row "contact-plan --torque-limit 1" contact-plan --object "$O" --goal 180 --torque-limit 1
row "contact-plan --start-right 40 --start-left 0" contact-plan --object "$O" --goal 90 --start-right 40 --start-left 0
row "contact-plan --start-right 0 --start-left 4" contact-plan --object "$O" --goal 90 --start-right 0 --start-left 4
row "contact-plan --config (unknown key torque_limt)" contact-plan --object "$O" --goal 90 --config planner-unknown.toml
row "contact-plan --config (angle_step_deg = 7)" contact-plan --object "$O" --goal 90 --config planner-step.toml
row "contact-plan --object (2 contacts at 0.2 m: no plan)" contact-plan --object obj-good.toml --goal 90
