# map_server: serves a Nav2-format map (YAML + PGM) on `map` (transient-local).
map_server:
  ros__parameters:
    map: lab                 # map name (ballbot_hw_sim/maps/<name>.yaml) or a map YAML path
    frame_id: map            # frame of the published OccupancyGrid
