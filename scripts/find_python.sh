#!/usr/bin/env bash
# Print the path of a Python 3.12 interpreter (falling back to a newer 3.x), or fail clearly.
# Looks at $PYTHON, then PATH, then pyenv versions, then uv-managed Pythons.
set -u
minor_of() { "$1" -c 'import sys; print(sys.version_info[1] if sys.version_info[0] == 3 else 0)' 2>/dev/null; }
candidates() {
  [ -n "${PYTHON:-}" ] && echo "$PYTHON"
  for name in python3.12 python3.13 python3; do command -v "$name" 2>/dev/null; done
  if command -v pyenv >/dev/null 2>&1; then
    for v in $(pyenv versions --bare 2>/dev/null | grep -E '^3\.1[2-9]' | sort -V); do
      PYENV_VERSION="$v" pyenv which python3 2>/dev/null
    done
  fi
  command -v uv >/dev/null 2>&1 && uv python find '>=3.12' 2>/dev/null
}
best=""; best_minor=99
while read -r path; do
  [ -n "$path" ] || continue
  m=$(minor_of "$path") || continue
  [ -n "$m" ] && [ "$m" -ge 12 ] || continue
  if [ "$m" -eq 12 ]; then echo "$path"; exit 0; fi
  if [ "$m" -lt "$best_minor" ]; then best="$path"; best_minor=$m; fi
done < <(candidates)
if [ -n "$best" ]; then echo "$best"; exit 0; fi
echo "error: no Python >= 3.12 found (tried \$PYTHON, python3.12/3.13/3 on PATH, pyenv, uv)." >&2
echo "Install one (e.g. 'pyenv install 3.12') or set PYTHON=/path/to/python3.12." >&2
exit 1
