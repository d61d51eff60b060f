# Sourced by the device scripts (gpu-check.sh, device-session.sh): packages the device image
# may lack come carried as .deb files (scripts/fetch-device-debs.sh) and are unpacked beside the
# system, never over it, then put on the search paths.
if [ -d .device-debs ]; then
  for deb in .device-debs/*.deb; do
    pkg=$(dpkg-deb -f "$deb" Package)
    dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" && continue
    dpkg -x "$deb" /opt/raylab-deps && echo "  unpacked $pkg"
  done
  export CMAKE_PREFIX_PATH=/opt/raylab-deps/usr${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}
  export PATH=/opt/raylab-deps/usr/bin:$PATH
  export LD_LIBRARY_PATH=/opt/raylab-deps/usr/lib/x86_64-linux-gnu${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
fi
