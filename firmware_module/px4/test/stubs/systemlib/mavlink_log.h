#pragma once
typedef void *orb_advert_t;
void mavlink_log_warning(orb_advert_t *pub, const char *fmt, ...)
	__attribute__((format(printf, 2, 3)));
void mavlink_log_info(orb_advert_t *pub, const char *fmt, ...)
	__attribute__((format(printf, 2, 3)));
