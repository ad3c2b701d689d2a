"""cgavs.pipelines"""
