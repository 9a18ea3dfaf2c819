relight_test(common_status_test status_test.cc)
