# The quadnav CLI: main.cpp plus one cmd_<name>.cpp per subcommand (each registers itself).
# imgcodecs reads and writes the data sets' PNG files. imgproc serves one offline step only:
# the rendered hall's photographs are area-resampled to power-of-two textures (cv::INTER_AREA,
# hall_textures.hpp, for render, track --images and experiment --images) before their mip
# pyramid is built. The library headers never use it.
quadnav_find_opencv(imgcodecs imgproc)
file(GLOB QUADNAV_CLI_COMMANDS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cmd_*.cpp)
add_executable(quadnav_cli main.cpp ${QUADNAV_CLI_COMMANDS})
set_target_properties(quadnav_cli PROPERTIES OUTPUT_NAME quadnav)
target_include_directories(quadnav_cli PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(quadnav_cli PRIVATE quadnav::quadnav opencv_imgcodecs opencv_imgproc
                      quadnav_project_options)
find_package(Threads REQUIRED)
target_link_libraries(quadnav_cli PRIVATE Threads::Threads)

# CLI tests: every subcommand answers --help (exit 0, its usage) and refuses an unknown option
# (exit 2, a clear error), and a few commands run end to end on shipped or simulated data.
if(QUADNAV_BUILD_TESTS)
  set(_q ${CMAKE_CROSSCOMPILING_EMULATOR} $<TARGET_FILE:quadnav_cli>)
  string(REPLACE ";" "|" _q_arg "${_q}")
  # Runs `quadnav ARGN`, expects exit code `rc` and output matching `regex`. Called from
  # quadnav_cli_test_writes, it also expects the file that function names.
  function(quadnav_cli_test name rc regex)
    string(REPLACE ";" "|" _args "${ARGN}")
    set(_file_args)
    if(DEFINED _cli_expect_file)
      set(_file_args "-DEXPECT_FILE=${_cli_expect_file}" "-DEXPECT_FILE_REGEX=${_cli_expect_file_regex}")
    endif()
    add_test(NAME cli_${name}
             COMMAND ${CMAKE_COMMAND} "-DCMD=${_q_arg}|${_args}" -DEXPECT_RC=${rc}
                     "-DEXPECT_REGEX=${regex}" ${_file_args}
                     -P ${PROJECT_SOURCE_DIR}/cmake/quadnavRunExpect.cmake)
    set_tests_properties(cli_${name} PROPERTIES LABELS "cli" TIMEOUT 600)
  endfunction()
  # The same with exit code 0, and the command must write `file`, which must match `file_regex`.
  function(quadnav_cli_test_writes name file file_regex)
    set(_cli_expect_file "${file}")
    set(_cli_expect_file_regex "${file_regex}")
    quadnav_cli_test(${name} 0 "" ${ARGN})
  endfunction()
  foreach(_cmd_src IN LISTS QUADNAV_CLI_COMMANDS)
    get_filename_component(_cmd ${_cmd_src} NAME_WE)
    string(REGEX REPLACE "^cmd_" "" _cmd ${_cmd})
    quadnav_cli_test(${_cmd}_help 0 "usage: quadnav ${_cmd}" ${_cmd} --help)
    quadnav_cli_test(${_cmd}_bad_option 2 "error: unknown option --no-such-option" ${_cmd} --no-such-option)
  endforeach()
  quadnav_cli_test(unknown_command 2 "error: unknown command" no-such-command)
  quadnav_cli_test(version 0 "quadnav [0-9]+\\.[0-9]+\\.[0-9]+" --version)
  quadnav_cli_test(track_fused_json 0 "\"cross_track\": {\"rmse\": [0-9.]+, \"max\": [0-9.]+}"
                   track --pose-source fused --seconds 20 --seed 3 --json)
  quadnav_cli_test(track_bad_source 2 "error: --pose-source expects" track --pose-source gps)
  quadnav_cli_test(track_images_json 0 "\"images\": true.*\"cross_track\": {\"rmse\": [0-9.]+"
                   track --images --route corner --seconds 1 --size 320x240
                   --textures ${PROJECT_SOURCE_DIR}/tests/data/render --json)
  # the stale-guide bound: on by default (0.1 m), `--guide-sigma off` turns it off
  quadnav_cli_test(track_help_guide_sigma 0 "--guide-sigma M\\|off.*default 0\\.1;.*off \\(or inf\\) turns the bound off"
                   track --help)
  # replay's --help takes the ORB spread defaults from features::orb_params (no literal copy).
  quadnav_cli_test(replay_help_orb_defaults 0 "default 0\\.4;.*default anms.*c_robust 1;.*default 2;"
                   replay --help)
  quadnav_cli_test(track_images_guide_default 0 "\"guide\": {\"bound\": 0\\.1000, \"sigma_max\": "
                   track --images --route corner --seconds 1 --size 320x240
                   --textures ${PROJECT_SOURCE_DIR}/tests/data/render --json)
  quadnav_cli_test(track_images_guide_off 0 "\"guide\": {\"bound\": null, \"sigma_max\": "
                   track --images --route corner --seconds 1 --size 320x240 --guide-sigma off
                   --textures ${PROJECT_SOURCE_DIR}/tests/data/render --json)
  quadnav_cli_test(track_bad_guide_sigma 2 "error: --guide-sigma expects metres in \\[0\\.001, 100\\] or off, got '0'"
                   track --images --guide-sigma 0)
  quadnav_cli_test(track_light_needs_images 2 "error: --light needs --images" track --light 0.5)
  # night: the photos named or every image of --lowlight; none found or unreadable is an error
  quadnav_cli_test(night_missing_photo 2 "error: no such night photo '.*no_such_photo.png'"
                   night ${CMAKE_CURRENT_BINARY_DIR}/no_such_photo.png)
  quadnav_cli_test(night_empty_lowlight 2 "error: --lowlight '.*' holds no image files"
                   night --lowlight ${PROJECT_SOURCE_DIR}/cmake)
  quadnav_cli_test(night_one_photo 0 "exposure 0\\.10, 5 noise seeds \\| [0-9]+ / [0-9]+, 0\\.[0-9]+.*780.png vs warped copy \\| [0-9]+ / [0-9]+, 0\\.[0-9]+ \\| [0-9]+ / [0-9]+, 0\\.[0-9]+ \\| (0\\.[0-9]+|not reached) \\| (0\\.[0-9]+|not reached) \\|.*under 14 view changes.*\\| 780.png \\| [0-9]+ / [0-9]+, 0\\.[0-9]+ \\| [0-9]+ / [0-9]+, 0\\.[0-9]+ \\| (0\\.[0-9]+|not reached) \\| (0\\.[0-9]+|not reached) \\|"
                   night ${PROJECT_SOURCE_DIR}/tests/data/lowlight/780.png --exposures 0.1 --brief
                   --data ${PROJECT_SOURCE_DIR}/tests/data)
  # about 6 s natively (17 darkened frames x 30 policies); not repeated under qemu
  set_tests_properties(cli_night_one_photo PROPERTIES LABELS "cli;slow")
  # features: the spread options are replay's (orb_spread_options.hpp), and per-stage medians
  set(_ll ${PROJECT_SOURCE_DIR}/tests/data/lowlight/780.png)
  quadnav_cli_test(features_json 0 "\"keypoints\": 1000, \"per_level\": \\[[0-9, ]+\\], \"spread\": 0\\.4, \"spread_by\": \"anms\", \"anms_pool\": 2, \"repeat\": 2, \"median_ms\": [0-9.]+, \"stages_median_ms\": {\"enhance\": [0-9.]+, \"pyramid\""
                   features ${_ll} --agc truncated --repeat 2 --json)
  quadnav_cli_test(features_spread_orbslam 0 "\"spread\": \"orbslam\", \"spread_by\": \"quadtree\", \"anms_pool\": 0,"
                   features ${_ll} --spread orbslam --repeat 1 --json)
  quadnav_cli_test(features_bad_spread_by 2 "error: --spread-by expects quadtree or anms, got 'grid'"
                   features ${_ll} --spread-by grid)
  # features --out: keypoints (x y octave angle response size) and descriptors, cv::FileStorage;
  # a path that cannot be written is an error (exit 1)
  set(_euroc_frame ${PROJECT_SOURCE_DIR}/tests/data/euroc/V1_01_easy_mini/mav0/cam0/data/1403715274312143104.png)
  quadnav_cli_test_writes(features_out ${CMAKE_CURRENT_BINARY_DIR}/features_out.yml
                          "columns: x y octave angle response size\nkeypoints: !!opencv-matrix\n +rows: 1000\n +cols: 6\n +dt: f.*descriptors: !!opencv-matrix\n +rows: 1000\n +cols: 32\n +dt: u"
                          features ${_euroc_frame} --repeat 0 --out ${CMAKE_CURRENT_BINARY_DIR}/features_out.yml)
  quadnav_cli_test(features_out_unwritable 1 "error: cannot write .*no_such_dir/k.yml"
                   features ${_euroc_frame} --repeat 0 --out ${CMAKE_CURRENT_BINARY_DIR}/no_such_dir/k.yml)
  quadnav_cli_test(experiment_bad_drift 2 "error: --visual-drift takes on, off or a scale" experiment --visual-drift 11)
  set(_sim ${CMAKE_CURRENT_BINARY_DIR}/cli_sim)
  quadnav_cli_test(simulate_short 0 "" simulate --seconds 8 --seed 2 --out ${_sim})
  quadnav_cli_test(simulate_route_file 0 "" simulate --seconds 2 --seed 2 --open
                   --route ${PROJECT_SOURCE_DIR}/tests/data/routes/corridor.txt
                   --out ${CMAKE_CURRENT_BINARY_DIR}/cli_sim_corridor)
  quadnav_cli_test(simulate_bad_route 2 "error: malformed.txt:3: expected 'x y'" simulate
                   --route ${PROJECT_SOURCE_DIR}/tests/data/routes/malformed.txt
                   --out ${CMAKE_CURRENT_BINARY_DIR}/cli_sim_bad)
  quadnav_cli_test(fuse_simulated 0 "\"fused_samples\": [1-9][0-9]+"
                   fuse --imu ${_sim}/imu0.csv --poses ${_sim}/visual_poses_tum.txt --out ${_sim}/fused.txt
                   --out-smoothed ${_sim}/fused_smoothed.txt --json)
  quadnav_cli_test(evaluate_simulated 0 "\"pairs\": [1-9][0-9]+"
                   evaluate ${_sim}/visual_poses_tum.txt ${_sim}/groundtruth_tum.txt --align se3 --json)
  quadnav_cli_test(evaluate_fused 0 "\"pairs\": [1-9][0-9]+"
                   evaluate ${_sim}/fused.txt ${_sim}/groundtruth_tum.txt --align se3 --json)
  quadnav_cli_test(evaluate_smoothed 0 "\"pairs\": [1-9][0-9]+"
                   evaluate ${_sim}/fused_smoothed.txt ${_sim}/groundtruth_tum.txt --align se3 --json)
  quadnav_cli_test(evaluate_missing_file 1 "error: .*no_such_file" evaluate no_such_file.txt no_such_file2.txt)
  set_tests_properties(cli_fuse_simulated cli_evaluate_simulated PROPERTIES DEPENDS cli_simulate_short)
  set_tests_properties(cli_evaluate_fused cli_evaluate_smoothed PROPERTIES DEPENDS cli_fuse_simulated)
  # replay on folders it has never seen: a malformed data.csv names its
  # line and exits 2; a rendered odd-sized rig (751x479) replays end to end
  quadnav_cli_test(replay_malformed_csv 2 "error: .*cam0/data.csv:3: timestamp '10O0050000'"
                   replay ${PROJECT_SOURCE_DIR}/tests/data/vo/malformed_csv --out ${CMAKE_CURRENT_BINARY_DIR}/cli_replay_bad)
  quadnav_cli_test(replay_missing_folder 2 "error: .*no_such_folder"
                   replay ${CMAKE_CURRENT_BINARY_DIR}/no_such_folder --out ${CMAKE_CURRENT_BINARY_DIR}/cli_replay_bad)
  set(_odd ${CMAKE_CURRENT_BINARY_DIR}/cli_render_751x479)
  quadnav_cli_test(render_odd_size 0 "" render --size 751x479 --seconds 2 --seed 36 --subframes 1
                   --textures ${PROJECT_SOURCE_DIR}/tests/data/render --out ${_odd})
  quadnav_cli_test(replay_odd_size 0 "\"spread\":0\\.4,\"spread_by\":\"anms\",\"anms_pool\":2,.*\"width\":751,\"height\":479,.*\"tracked_share\":(1\\.0000|0\\.9[5-9])"
                   replay ${_odd} --out ${_odd}/replay --no-fuse --json)
  set_tests_properties(cli_replay_odd_size PROPERTIES DEPENDS cli_render_odd_size)
  # the ORB spread share (docs/features.md measures the VO accuracy of each)
  quadnav_cli_test(replay_bad_spread 2 "error: --spread expects a share in \\(0, 1\\] or orbslam, got '0'"
                   replay ${_odd} --out ${_odd}/replay --spread 0)
  quadnav_cli_test(replay_spread_orbslam 0 "\"spread\":\"orbslam\",.*\"tracked_share\":(1\\.0000|0\\.9[5-9])"
                   replay ${_odd} --out ${_odd}/replay_orbslam --no-fuse --json --spread orbslam)
  quadnav_cli_test(replay_spread_share 0 "\"spread\":0\\.2,.*\"tracked_share\":(1\\.0000|0\\.9[5-9])"
                   replay ${_odd} --out ${_odd}/replay_spread --no-fuse --json --spread 0.2)
  quadnav_cli_test(replay_spread_quadtree 0 "\"spread\":0\\.4,\"spread_by\":\"quadtree\",\"anms_pool\":0,.*\"tracked_share\":(1\\.0000|0\\.9[5-9])"
                   replay ${_odd} --out ${_odd}/replay_quadtree --no-fuse --json --spread-by quadtree)
  quadnav_cli_test(replay_anms_all 0 "\"spread\":0\\.4,\"spread_by\":\"anms\",\"anms_pool\":0,.*\"tracked_share\":(1\\.0000|0\\.9[5-9])"
                   replay ${_odd} --out ${_odd}/replay_anms --no-fuse --json --anms-pool 0)
  quadnav_cli_test(replay_bad_anms_pool 2 "error: --anms-pool expects 0 or a value in \\[1, 64\\]"
                   replay ${_odd} --out ${_odd}/replay --anms-pool 0.5)
  quadnav_cli_test(replay_anms_pool_quadtree 2 "error: --anms-pool applies to --spread-by anms"
                   replay ${_odd} --out ${_odd}/replay --spread-by quadtree --anms-pool 2)
  quadnav_cli_test(replay_bad_spread_by 2 "error: --spread-by expects quadtree or anms, got 'grid'"
                   replay ${_odd} --out ${_odd}/replay --spread-by grid)
  set_tests_properties(cli_replay_spread_orbslam cli_replay_spread_share cli_replay_spread_quadtree
                       cli_replay_anms_all PROPERTIES DEPENDS cli_render_odd_size)
  # replay on a real moving EuRoC sequence with IMU (MH_01_handheld_150 from the optional
  # ../shared/data; absent: the test is registered disabled, i.e. skipped): >= 100 of the 150
  # frames tracked, the fusion ran, and both ATEs are objects with >= 100 pairs and an RMSE
  # under 0.1 m (not null, not nan), and the smoothed VO + IMU trajectory's ATE below VO's over
  # the same frames (smoothed_over_vo < 1). docs/vo.md measures them.
  if(NOT DEFINED QUADNAV_SHARED_DATA_DIR)
    set(QUADNAV_SHARED_DATA_DIR ${PROJECT_SOURCE_DIR}/../shared/data)
  endif()
  set(_hh ${QUADNAV_SHARED_DATA_DIR}/euroc/MH_01_handheld_150)
  quadnav_cli_test(replay_euroc_handheld 0 "\"tracked\":1[0-9][0-9],.*\"fusion\":\"fused[^\"]*\",.*\"vo_ate\":{\"pairs\":1[0-9][0-9],\"rmse\":0\\.0[0-9]+,.*\"fused_ate\":{\"pairs\":1[0-9][0-9],\"rmse\":0\\.0[0-9]+,.*\"smoothed_over_vo\":0\\.[0-9]+,"
                   replay ${_hh} --out ${CMAKE_CURRENT_BINARY_DIR}/cli_replay_handheld --json)
  # about 4 s natively (150 stereo pairs); not repeated under qemu
  set_tests_properties(cli_replay_euroc_handheld PROPERTIES LABELS "cli;slow")
  if(NOT EXISTS ${_hh}/mav0/cam0/data.csv OR NOT EXISTS ${_hh}/mav0/imu0/data.csv)
    set_tests_properties(cli_replay_euroc_handheld PROPERTIES DISABLED TRUE)
  endif()
  # replay on a real KITTI odometry folder in its own layout (KITTI 00, first 100 frames, from
  # the optional ../shared/data; absent: registered disabled): given the data set root, every
  # frame tracked, no fusion (KITTI has no IMU) and an ATE RMSE under 1 % of the 84 m path
  # (0.84 m); given sequences/00 with --max-frames 20, the same layout and 20 frames scored
  # against poses/00.txt. docs/vo.md measures them. A malformed calib.txt names its line.
  set(_kitti ${QUADNAV_SHARED_DATA_DIR}/kitti/odometry_00_first100)
  quadnav_cli_test(replay_kitti_root 0 "\"layout\":\"kitti\",.*\"row_aligned\":true,\"remapped\":false,.*\"tracked\":100,.*\"fusion\":\"no imu[^\"]*\",.*\"vo_ate\":{\"pairs\":100,\"rmse\":0\\.([0-7][0-9]*|8[0-3][0-9]*),"
                   replay ${_kitti} --out ${CMAKE_CURRENT_BINARY_DIR}/cli_replay_kitti --json)
  quadnav_cli_test(replay_kitti_sequence 0 "\"layout\":\"kitti\",.*\"frames\":20,\"tracked\":20,.*\"vo_ate\":{\"pairs\":20,\"rmse\":0\\.[0-9]+,"
                   replay ${_kitti}/sequences/00 --out ${CMAKE_CURRENT_BINARY_DIR}/cli_replay_kitti_seq --json
                   --max-frames 20)
  if(NOT EXISTS ${_kitti}/sequences/00/calib.txt OR NOT EXISTS ${_kitti}/poses/00.txt)
    set_tests_properties(cli_replay_kitti_root cli_replay_kitti_sequence PROPERTIES DISABLED TRUE)
  endif()
  quadnav_cli_test(replay_kitti_malformed_calib 2 "error: .*sequences/00/calib\\.txt:2: P1 needs 12 numbers"
                   replay ${PROJECT_SOURCE_DIR}/tests/data/kitti/malformed_calib --out ${CMAKE_CURRENT_BINARY_DIR}/cli_replay_bad)
endif()
if(QUADNAV_BUILD_TESTS)
  # the fusion robustness suite on one shipped cut, two held-out seeds: both runs scored
  quadnav_cli_test(suite_cut 0 "\"runs\": 2, \"failed\": 0, \"mean_rmse_ratio\": 0\\.[0-9]+"
                   suite --tests ${PROJECT_SOURCE_DIR}/tests/data --streams cut_v102 --seeds 2000:2002 --json)
  # the same with --smooth: the smoothed trajectory scored on both runs
  quadnav_cli_test(suite_cut_smooth 0 "\"runs\": 2, \"failed\": 0, .*\"smoothed_runs\": 2, \"mean_smoothed_ratio\": 0\\.[0-9]+"
                   suite --tests ${PROJECT_SOURCE_DIR}/tests/data --streams cut_v102 --seeds 2000:2002 --smooth --json)
  quadnav_cli_test(suite_bad_seeds 2 "error: --seeds expects A:B" suite --seeds 5)
endif()
