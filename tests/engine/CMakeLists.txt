relight_test(engine_rfp_cholesky_test rfp_cholesky_test.cc)
relight_test(engine_radiosity_system_test radiosity_system_test.cc)
relight_test(engine_job_cost_test job_cost_test.cc)
relight_test(engine_iterative_solvers_test iterative_solvers_test.cc)
relight_test(engine_form_factors_test form_factors_test.cc)
relight_test(engine_scene_test scene_test.cc)
relight_test(engine_mesher_test mesher_test.cc)
relight_test(engine_scene_file_test scene_file_test.cc)
relight_test(engine_parallel_test parallel_test.cc)
relight_test(engine_multi_rhs_test multi_rhs_test.cc)
relight_test(engine_photometry_test photometry_test.cc)
# The hand-written IES and EULUMDAT files, read from the source tree.
target_compile_definitions(engine_photometry_test PRIVATE
  RELIGHT_PHOTOMETRY_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data/photometry")
relight_test(engine_direct_lighting_test direct_lighting_test.cc)
relight_test(engine_point_gather_test point_gather_test.cc)
# The gathers again on the baseline kernels (GEMM), as on a CPU without AVX2.
add_test(NAME engine_point_gather_baseline_cpu
         COMMAND engine_point_gather_test --gtest_filter=*Plain*:*WorkPlane*:*EmittingFloor*)
set_tests_properties(engine_point_gather_baseline_cpu PROPERTIES ENVIRONMENT RELIGHT_CPU_BASELINE=1)
relight_test(engine_calc_grid_test calc_grid_test.cc)
