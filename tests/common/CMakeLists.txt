relight_test(common_status_test status_test.cc)
relight_test(common_check_test check_test.cc)
relight_test(common_mutex_test mutex_test.cc)
