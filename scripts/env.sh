# Source this file: activates .venv, puts it on AMENT_PREFIX_PATH and sources install/.
_eac_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# colcon's and the venv's scripts read unset variables: relax nounset while sourcing them
case $- in *u*) _eac_nounset=1; set +u ;; *) _eac_nounset=0 ;; esac
# shellcheck disable=SC1091
source "$_eac_root/.venv/bin/activate"
case ":${AMENT_PREFIX_PATH:-}:" in
  *":$_eac_root/.venv:"*) ;;
  *) export AMENT_PREFIX_PATH="$_eac_root/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
esac
if [ -f "$_eac_root/install/setup.bash" ]; then
  # shellcheck disable=SC1091
  source "$_eac_root/install/setup.bash"
fi
[ "$_eac_nounset" = 1 ] && set -u
unset _eac_root _eac_nounset
