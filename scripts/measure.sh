# The start every measurement script shares, sourced after `set -euo
# pipefail` and `cd` to the repository root with the script's arguments
# and DEFAULT_SEEDS set: a release build as $G, a scratch folder $dir
# removed on exit, and the seeds to run in the array `seeds` (the
# arguments, else DEFAULT_SEEDS).
cargo build --release --quiet
G=target/release/glovetrack
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
seeds=(${SEEDS:-$DEFAULT_SEEDS})
