#!/bin/sh
# Make ROS 1 (Debian's own packages) available to the project's virtual environment, for `harvest-servo ros ...`
# and `make ros-test` (docs/ros.md).
#  1. Installs the Debian packages the node needs, only those missing: `ros-core` where the distribution has it
#     (Debian 12: roscore, rospy, rosbag, rostopic, ...), plus the python3 message packages and tf2; elsewhere the
#     individual packages. Needs root and apt-get; otherwise it prints the command to run and carries on.
#  2. Writes `zz_ros_dist_packages.pth` into the venv's site-packages: it appends the system dist-packages directory
#     to sys.path, *after* the venv's own site-packages, so the venv's numpy/yaml win.
# Idempotent: a second run installs nothing and rewrites the same .pth. Exit status 0 unless asked with --strict,
# where it fails when `import rospy` still does not work from the venv.
# Usage: sh scripts/ensure_ros.sh [VENV_DIR] [--strict]   (VENV_DIR defaults to .venv)
VENV=.venv
STRICT=0
for arg in "$@"; do
    case "$arg" in
        --strict) STRICT=1 ;;
        *) VENV="$arg" ;;
    esac
done

MSG_PKGS="python3-rospy python3-rosbag python3-tf2-ros python3-std-msgs python3-sensor-msgs python3-geometry-msgs \
python3-visualization-msgs python3-diagnostic-msgs python3-tf2-msgs python3-rosgraph-msgs python3-trajectory-msgs"
CORE_PKGS="python3-roslaunch python3-rosmaster python3-rostopic python3-rosnode python3-rosparam python3-rosgraph rosout"

installed() {
    dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q "install ok installed"
}

available() {
    apt-cache policy "$1" 2>/dev/null | grep -q 'Candidate: [^(]'
}

if command -v dpkg-query >/dev/null 2>&1 && command -v apt-get >/dev/null 2>&1; then
    WANT=""
    if available ros-core || ! command -v apt-cache >/dev/null 2>&1; then
        BASE="ros-core"
    else
        BASE="$CORE_PKGS"
    fi
    for p in $BASE $MSG_PKGS; do
        installed "$p" || WANT="$WANT $p"
    done
    if [ -n "$WANT" ]; then
        if [ "$(id -u 2>/dev/null)" = "0" ]; then
            echo "installing ROS 1 Debian packages:$WANT"
            DEBIAN_FRONTEND=noninteractive apt-get update -qq >/dev/null 2>&1
            # shellcheck disable=SC2086
            if ! DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $WANT >/dev/null; then
                echo "warning: could not install:$WANT; the ROS tests will be skipped" >&2
            fi
        else
            echo "warning: ROS 1 packages missing:$WANT" >&2
            echo "         install them with: sudo apt-get install --no-install-recommends$WANT" >&2
        fi
    fi
else
    echo "warning: no dpkg/apt-get here; install ROS 1 (rospy, rosbag, tf2_ros, roscore) yourself" >&2
fi

# The .pth: only when the venv exists and the system has a dist-packages directory with rospy in it.
if [ -x "$VENV/bin/python" ]; then
    SITE=$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
    DIST=""
    for d in /usr/lib/python3/dist-packages /opt/ros/noetic/lib/python3/dist-packages; do
        if [ -d "$d/rospy" ]; then
            DIST="$d"
            break
        fi
    done
    if [ -n "$DIST" ] && [ -d "$SITE" ]; then
        # A .pth line starting with `import` runs; appending keeps the venv's own packages first.
        printf 'import sys; sys.path.append("%s") if "%s" not in sys.path else None\n' "$DIST" "$DIST" \
            >"$SITE/zz_ros_dist_packages.pth"
    fi
    if "$VENV/bin/python" -c 'import rospy, rosbag, tf2_ros, sensor_msgs.msg' >/dev/null 2>&1; then
        echo "ROS 1: rospy importable from $VENV ($DIST)"
    else
        echo "warning: rospy is not importable from $VENV; the ROS tests will be skipped" >&2
        [ "$STRICT" = "1" ] && exit 1
    fi
fi
exit 0
