#!/usr/bin/env bash
# Renders the pictures of docs/gallery.md and writes the page, each picture under the exact
# command that made it.
#
#   scripts/gallery.sh                 # docs/gallery/*.png and docs/gallery.md, full size
#   scripts/gallery.sh --small DIR     # the same commands at 96×72, one ray per pixel, into DIR
#                                      # (DIR/gallery.md is the same page: the test compares it
#                                      # with docs/gallery.md, so the page's commands never rot)
#
# METARAY names the binary (default: `metaray` on the PATH, else target/release/metaray). Run
# from anywhere; the commands run in the repository root.
set -euo pipefail
cd "$(dirname "$0")/.."

small=0
out=docs/gallery
page=docs/gallery.md
if [ "${1:-}" = "--small" ]; then
  [ $# -eq 2 ] || { echo "usage: scripts/gallery.sh [--small DIR]" >&2; exit 2; }
  small=1
  out=$2
  page=$2/gallery.md
elif [ $# -ne 0 ]; then
  echo "usage: scripts/gallery.sh [--small DIR]" >&2
  exit 2
fi
mkdir -p "$out"
metaray=${METARAY:-$(command -v metaray || echo target/release/metaray)}

fluid="--particles tests/data/ParticleData_Fluid_50.bgeo --particle-radius 0.025 --fov 26"

# name | caption | arguments after `metaray render` (the picture's -o is added), or after
# `metaray` for a viewer entry (`view …`: its window is saved with --screenshot-window; without a
# display it runs under xvfb-run)
entries=(
  "paper-1k|The paper's first demo: 1 000 balls, shadows, three mirror levels (640×480, 1 ray per pixel).|--demo paper-1k"
  "paper-3k|3 000 balls at t = 2.5 s, four rays per pixel.|--demo paper-3k --time 2.5 --width 800 --height 600"
  "paper-200k|200 000 balls, the paper's largest scene.|--demo paper-200k --width 800 --height 600 --spp 1"
  "paper-1k-frame-0060|One frame of the demo's animation: frame 60 of 24 fps, with a frame-number pattern as sequences use.|--demo paper-1k --frames 60..61 --fps 24"
  "fluid-water|A SPlisHSPlasH fluid frame (4 732 particles, BGEO) as a fluid: splashsurf's particle radius convention, glassy water.|$fluid --transparency 0.85 --ior 1.33 --mirror 0.05 --spp 4 --max-depth 6"
  "fluid-water-anisotropic|The same water with --anisotropic: Yu & Turk's kernels, stretched along each particle's neighbours, make the free surface flat instead of one bump per particle (traced exactly, as ellipsoids).|$fluid --anisotropic --transparency 0.85 --ior 1.33 --mirror 0.05 --spp 4 --max-depth 6"
  "fluid-water-path|The same anisotropic water path-traced (--integrator path): glass of index 1.33 that absorbs red most (Beer–Lambert), lit by an HDR sky (examples/sky.hdr, made by scripts/make_sky.py) whose 8° sun gives soft shadows, so the checks show through the water, tinted blue where it is deepest; --clamp 2 quiets the sparkles of sunlight refracted onto the floor (light that only BSDF samples find), at the cost of some of its energy. 48 samples a pixel, denoised (--denoise: Open Image Denoise 2, guided by the albedo and normal found through the water), and blurred by the particles' own velocities over half of a 1/24 s frame (--shutter 0.5).|$fluid --anisotropic --integrator path --material glass --ior 1.33 --absorption 1.6,0.5,0.25 --environment examples/sky.hdr --clamp 2 --spp 48 --denoise --shutter 0.5"
  "fluid-velocity|The same frame colored by its velocity attribute (viridis).|$fluid --color-by velocity --colormap viridis --spp 4"
  "fluid-depth|Depth AOV of the frame as a 16-bit PNG (nearest white; --aov depth -o x.pfm keeps the distances).|$fluid --aov depth"
  "fluid-normal|Normal AOV of the frame, (n + 1) / 2.|$fluid --aov normal"
  "viewer|metaray view: the paper-1k demo in the viewer's window after a scripted orbit and zoom (examples/view-orbit.txt), with its overlay and settings panel; a window the size of the picture.|view --demo paper-1k --script examples/view-orbit.txt"
  "ellipsoids|Explicit ellipsoids from a CSV (examples/ellipsoids.csv): per ball the semi-axes in radii (sx, sy, sz) and a rotation (qw, qx, qy, qz), blended where they meet.|--particles examples/ellipsoids.csv --mirror 0.1 --spp 4"
  "protein|HIV capsid C-terminal domain from the PDB (1A8O.pdb, 644 atoms): van der Waals radii, colored by element (CPK).|--particles tests/data/1A8O.pdb --mirror 0.05 --spp 4"
  "protein-path|The protein path-traced: diffuse atoms under the HDR sky and a sphere light (radius 8 Å), with soft shadows and light between the atoms.|--particles tests/data/1A8O.pdb --integrator path --environment examples/sky.hdr --sphere-light 45,80,50,8,30,30,30 --spp 64"
  "protein-ao|Its ambient-occlusion buffer (--aov ao, within 4 × the mean support radius), as molecular viewers shade.|--particles tests/data/1A8O.pdb --aov ao --spp 64"
)

{
  echo "# Gallery"
  echo
  echo "Every picture here was made by the command under it, run from the repository root; made"
  echo "by \`scripts/gallery.sh\`, which a test runs at a small size so that these commands keep"
  echo "working."
  echo
} >"$page.partial"

for entry in "${entries[@]}"; do
  IFS='|' read -r name caption arguments <<<"$entry"
  if [[ $arguments == *--frames* ]]; then
    # The pattern's frame number makes the file name (…-frame-0060.png).
    picture="${name%-[0-9][0-9][0-9][0-9]}-{:04}.png"
  else
    picture="$name.png"
  fi
  if [[ $arguments == view* ]]; then
    command=(view)
    arguments=${arguments#view }
    saves="--screenshot $out/$name-picture.png --screenshot-window $out/$picture"
    shown="metaray view $arguments --screenshot docs/gallery/$name-picture.png --screenshot-window docs/gallery/$picture"
    runner=()
    if [ -z "${DISPLAY:-}" ] && [ -z "${WAYLAND_DISPLAY:-}" ]; then
      runner=(xvfb-run -a -s "-screen 0 1280x1024x24")
    fi
  else
    command=(render)
    saves="-o $out/$picture"
    shown="metaray render $arguments -o docs/gallery/$picture"
    runner=()
  fi
  if [ $small -eq 1 ]; then
    # The same command with its size and rays per pixel replaced.
    arguments=$(echo " $arguments " | sed -E 's/ --(width|height|spp) [0-9]+/ /g')
    arguments="$arguments --width 96 --height 72 --spp 1"
  else
    echo "$shown" >&2
  fi
  # shellcheck disable=SC2086 # the arguments are words on purpose
  "${runner[@]}" "$metaray" "${command[@]}" $arguments $saves -q
  {
    echo "## $name"
    echo
    echo "$caption"
    echo
    echo "![$name](gallery/$name.png)"
    echo
    echo '```sh'
    echo "$shown"
    echo '```'
    echo
  } >>"$page.partial"
done
# The film clip: the benchmark's film workload (a generated splash written as SPlisHSPlasH's
# files, rendered as the water above with motion blur), its frames made into a GIF.
film="bench --film --film-size 480x270 --film-frames 12 --film-particles 20000 --no-reference"
if [ $small -eq 1 ]; then
  # The same command, smaller, without the GIF (ImageMagick's convert need not be installed).
  "$metaray" bench --film --film-size 48x27 --film-frames 2 --film-particles 2000 --no-reference --film-keep "$out/film" >/dev/null
else
  echo "metaray $film --film-keep target/film" >&2
  # shellcheck disable=SC2086 # the arguments are words on purpose
  "$metaray" $film --film-keep target/film
  # (CONVERT names ImageMagick's convert where another command of that name comes first.)
  "${CONVERT:-convert}" -delay 8 -loop 0 target/film/film_*.png -fuzz 2% -layers Optimize "$out/film.gif"
fi
{
  echo "## film"
  echo
  echo "A short clip of the film workload (\`metaray bench --film\`): a generated splash of 20 000 particles written as SPlisHSPlasH writes its frames (VTK with ids and velocities), anisotropic glass water under the HDR sky, 16 samples a pixel, denoised, motion-blurred over half of each 1/24 s frame (--shutter 0.5, the velocities from the files), 12 frames at 480×270 made into a GIF."
  echo
  echo "![film](gallery/film.gif)"
  echo
  echo '```sh'
  echo "metaray $film --film-keep target/film"
  echo "convert -delay 8 -loop 0 target/film/film_*.png -fuzz 2% -layers Optimize docs/gallery/film.gif"
  echo '```'
  echo
} >>"$page.partial"
mv "$page.partial" "$page"
