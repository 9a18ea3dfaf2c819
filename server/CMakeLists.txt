add_subdirectory(common)
add_subdirectory(engine)
add_subdirectory(service)
add_subdirectory(relightd)
