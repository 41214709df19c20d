#!/usr/bin/env bash
# Run the rl-zoo3 commands of the README (train, enjoy, record_video) and SB3's VecVideoRecorder
# test. rl-zoo3 pins moviepy, which pins pillow < 12, so they run in a venv of their own that
# sees the project's venv (default .venv) underneath: nothing in that venv changes.
#
#     bash scripts/check_rl_zoo3.sh [BASE_VENV] [ZOO_VENV]
set -euo pipefail
cd "$(dirname "$0")/.."
base=${1:-.venv}
zoo=${2:-.venv/zoo}  # inside the ignored .venv

"$base/bin/python" -c "import pa10_gym, stable_baselines3" # the base venv has the project
base_site=$("$base/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
python=$("$base/bin/python" -c 'import sys; print(sys._base_executable)')
[ -x "$zoo/bin/python" ] || "$python" -m venv "$zoo"
zoo_site=$("$zoo/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
echo "$base_site" > "$zoo_site/project-venv.pth"
"$zoo/bin/pip" install --quiet --disable-pip-version-check "rl_zoo3>=2.3"
PYTHONPATH=$PWD "$zoo/bin/python" -m pytest -q -p no:randomly -p no:cacheprovider \
    tests/test_interop_zoo.py tests/test_sb3_vec_env.py -k "zoo or video"
