# chutelab piv A B --out field.h5 --csv field.csv: exit 0, both files written, CSV header
# x,y,u,v,flag with one row per node; a missing image exits 2 with a one-line message.
file(REMOVE_RECURSE ${OUT})
file(MAKE_DIRECTORY ${OUT})
set(dir ${SHARED}/piv_ref/openpiv_test1)
if(NOT EXISTS ${dir}/exp1_001_a.bmp)
  if(DEFINED ENV{CI})  # under CI the reference pair must be there
    message(FATAL_ERROR "no ${dir} (the reference pairs of ../shared/piv_ref)")
  endif()
  message(STATUS "skipped: no ${dir}")
  return()
endif()
execute_process(COMMAND ${CHUTELAB} piv ${dir}/exp1_001_a.bmp ${dir}/exp1_001_b.bmp
                        --out ${OUT}/field.h5 --csv ${OUT}/field.csv
                RESULT_VARIABLE rc ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "chutelab piv failed (${rc}): ${err}")
endif()
foreach(f field.h5 field.csv field.h5.config.yaml)
  if(NOT EXISTS ${OUT}/${f})
    message(FATAL_ERROR "missing ${f}")
  endif()
endforeach()
file(STRINGS ${OUT}/field.csv lines)
list(LENGTH lines n)
list(GET lines 0 header)
if(NOT header STREQUAL "x,y,u,v,flag" OR NOT n EQUAL 714)
  message(FATAL_ERROR "field.csv: header '${header}', ${n} lines (want x,y,u,v,flag and 714)")
endif()
# h5py (when the system Python has it) sees the contract's datasets with named dimensions.
if(PYTHON)
  execute_process(COMMAND ${PYTHON} -c "import h5py, numpy" RESULT_VARIABLE no_h5py
                  OUTPUT_QUIET ERROR_QUIET)
  if(no_h5py EQUAL 0)
    execute_process(COMMAND ${PYTHON} ${CHECK} ${OUT}/field.h5 RESULT_VARIABLE rc
                    ERROR_VARIABLE err)
    if(NOT rc EQUAL 0)
      message(FATAL_ERROR "h5py check of field.h5 failed: ${err}")
    endif()
  endif()
endif()
execute_process(COMMAND ${CHUTELAB} piv ${OUT}/missing.png ${dir}/exp1_001_b.bmp
                        --out ${OUT}/bad.h5
                RESULT_VARIABLE rc ERROR_VARIABLE err)
if(NOT rc EQUAL 2 OR NOT err MATCHES "missing.png")
  message(FATAL_ERROR "missing image: exit ${rc}, '${err}' (want 2 naming the file)")
endif()
execute_process(COMMAND ${CHUTELAB} piv ${dir}/exp1_001_a.bmp ${dir}/exp1_001_b.bmp
                        --out ${OUT}/bad.h5 --set piv.passes[0].window=4
                RESULT_VARIABLE rc ERROR_VARIABLE err)
if(NOT rc EQUAL 2 OR NOT err MATCHES "piv.passes\\[0\\].window = 4")
  message(FATAL_ERROR "bad window: exit ${rc}, '${err}'")
endif()
message(STATUS "chutelab piv contract holds")
