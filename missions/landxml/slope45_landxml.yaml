# yaml-language-server: $schema=../../docs/schema/mission.schema.json
#
# slope45 (missions/slope45.yaml, the paper's experiment) written against a real site's files: the
# target is the design's "slope45 finished grade" TIN and the initial ground the "existing ground"
# survey, both LandXML in ETRS89 / UTM zone 32N (EPSG:25832). site.georeference places the site frame
# on the grid: the origin at E 465000, N 5247000, site +x 35 deg counter-clockwise from grid east
# (grid bearing 55 deg), site z = 0 at 312.40 m. Everything else is slope45's. The files are written by
# make_samples.py in this folder (docs/missions.md, "LandXML surfaces and the georeference").
name: slope45_landxml
description: slope45 with its target and initial ground read from LandXML surfaces on EPSG:25832

machine: ../machines/hx300.yaml

site:
  area: {x: [-10, 14], y: [-6, 13]}
  cell: 0.1
  georeference:
    crs: EPSG:25832            # ETRS89 / UTM zone 32N, as the files say (<CoordinateSystem epsgCode>)
    origin: [465000.0, 5247000.0]   # grid easting, northing of the site origin [m]
    rotation: 35               # deg: site +x, counter-clockwise from grid east
    elevation: 312.40          # m: grid elevation of site z = 0
  ground: {kind: landxml, file: slope45_survey.xml, surface: existing ground}

target: {kind: landxml, file: slope45_design.xml, surface: slope45 finished grade}

roi: {kind: rectangle, centre: [6.5, 3.5], depth: 3.0, width: 3.5, heading: 0}

tolerances:
  tip_grading_threshold: 0.50   # m: switch to tip grading once within this of the target
  final: 0.10                   # m: digging at a base location ends when |error| < 10 cm over
  fraction: 0.98                #    98 % of its share on the map: soil that falls at the crest runs down
                                #    to the toe, and a few per cent of the cells can hide a mound there
  inspection: {max_mean_abs_error: 0.10, max_error_std: 0.08, min_coverage: 0.9}

base_locations:
  - {x: -1.0, y: 2.4, yaw: 0}
  - {x: -1.0, y: 3.5, yaw: 0}
  - {x: -1.0, y: 4.6, yaw: 0}

dump_site:
  vertices: [[-6.5, 9.9], [-8.1, 7.6], [-8.7, 5.5], [-8.8, 3.5], [-8.7, 1.5], [-8.1, -0.6], [-6.5, -2.9],
             [-4.1, 0.0], [-4.8, 1.3], [-5.0, 2.5], [-5.0, 4.5], [-4.8, 5.7], [-4.1, 7.0]]
  release_height: 2.0   # m: the pile stays at most 1.5 m high (the default 0.5 m below it)

inspection:
  swing_range: 60      # deg, swing-only sweep (+-30 deg about the ROI)
  boom_angle: 35       # deg, held fixed: the camera looks at the face's middle, the stretched stick
                       # and curled bucket stay above the bank behind it
  stereo_pairs: 12

plugins:
  mapping: kalman_grid
  planning: dfs_astar
  mpc: osqp
  inspection: mvs_two_step

backend: {kind: sim}

executive:
  tick_rate_hz: 10
  max_duration_s: 14400
  max_dig_cycles: 80
  max_inspections: 3
