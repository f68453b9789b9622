# libFuzzer targets (make test-fuzz): each runs for a bounded time from its committed corpus.
foreach(target fuzz_trace fuzz_area fuzz_load)
  add_executable(${target} ${target}.cpp)
  target_link_libraries(${target} PRIVATE bvhlab)
  target_compile_options(${target} PRIVATE -fsanitize=fuzzer)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
endforeach()
